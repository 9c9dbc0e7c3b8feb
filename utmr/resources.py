"""Where the files the package ships live: ``data/`` (presets, templates) and ``qt_ui/``."""

from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent
DATA_DIR = PROJECT_ROOT / "data"
PRESETS_DIR = DATA_DIR / "presets"
TEMPLATES_DIR = DATA_DIR / "templates"
UI_DIR = PROJECT_ROOT / "qt_ui"


def preset_path(name: str) -> Path:
    """Path of a shipped preset, e.g. ``preset_path("phantom")`` -> ``data/presets/phantom.json``."""
    return PRESETS_DIR / f"{name}.json"


def ui_path(name: str) -> Path:
    """Path of a Qt Designer file in ``qt_ui/``, e.g. ``ui_path("main_window")``."""
    return UI_DIR / f"{name}.ui"
