"""The ground-truth labeller: :mod:`~utmr.labeler.model` (no Qt) holds a truth points file, the
current frame, selection, undo/redo and autosave; :mod:`~utmr.labeler.recovery` (no Qt) keeps
the labels of a scan without a labels file yet; :mod:`~utmr.labeler.slicer_export` (no Qt)
writes 3D Slicer markups; :mod:`~utmr.labeler.widget`, :mod:`~utmr.labeler.banner` and
:mod:`~utmr.labeler.visualiser` are the Qt pages on top."""
