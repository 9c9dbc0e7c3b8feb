"""The save question (utmr.gui.dialogs.save_file): the file name ends in the filter's suffix, and
replacing an existing file of that final name is asked about, the file dialog answered by a stub."""

import pytest

from utmr.gui import dialogs


def test_the_suffix_comes_from_the_chosen_filter():
    assert dialogs.filter_suffix("Presets (*.json)") == ".json"
    assert dialogs.filter_suffix("Slicer markups (*.mrk.json)") == ".mrk.json"
    assert dialogs.filter_suffix("Points files (*.json);;All files (*)") == ".json"
    assert dialogs.filter_suffix("All files (*)") is None


@pytest.fixture
def answers(monkeypatch):
    """``answers["name"]`` is what the file dialog returns; the questions asked are collected."""
    state = {"name": ("", ""), "replace": False, "asked": []}
    monkeypatch.setattr(dialogs, "save_name", lambda *a: state["name"])
    monkeypatch.setattr(dialogs, "confirm",
                        lambda parent, title, text: state["asked"].append(text) or state["replace"])
    return state


def test_a_typed_name_gets_the_suffix_and_an_existing_file_is_asked_about(answers, tmp_path):
    (tmp_path / "mine.json").write_text("old\n")
    answers["name"] = (str(tmp_path / "mine"), "Presets (*.json)")
    assert dialogs.save_file(None, "Save", "", "Presets (*.json)") is None  # No: nothing to write
    assert answers["asked"] == [f"{tmp_path / 'mine.json'} already exists. Replace it?"]
    answers["replace"] = True
    assert dialogs.save_file(None, "Save", "", "Presets (*.json)") == str(tmp_path / "mine.json")
    assert (tmp_path / "mine.json").read_text() == "old\n"


def test_names_the_dialog_itself_checked_are_not_asked_about_again(answers, tmp_path):
    (tmp_path / "mine.json").write_text("old\n")
    for typed, chosen in (("mine.json", "Presets (*.json)"), ("mine.JSON", "Presets (*.json)"),
                          ("notes", "All files (*)"), ("new", "Presets (*.json)")):
        answers["name"] = (str(tmp_path / typed), chosen)
        expected = tmp_path / ("new.json" if typed == "new" else typed)
        assert dialogs.save_file(None, "Save", "", "Presets (*.json)") == str(expected)
    assert answers["asked"] == []
    answers["name"] = ("", "")
    assert dialogs.save_file(None, "Save", "", "Presets (*.json)") is None  # cancelled


def test_a_name_with_the_last_part_of_a_longer_suffix_gets_the_whole(answers, tmp_path):
    for typed, expected in (("x.json", "x.mrk.json"), ("x", "x.mrk.json"), ("x.mrk.json", "x.mrk.json")):
        answers["name"] = (str(tmp_path / typed), "Slicer markups (*.mrk.json)")
        assert dialogs.save_file(None, "Export", "", "Slicer markups (*.mrk.json)") == str(tmp_path / expected)
