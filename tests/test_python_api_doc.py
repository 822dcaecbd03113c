"""docs/python-api.md's examples run and print what the page says (doctest)."""
import doctest
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "python-api.md"


def test_the_python_api_guide_runs_as_written():
    failures, tried = doctest.testfile(str(DOC), module_relative=False, verbose=False, report=True,
                                       optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert tried >= 15
    assert failures == 0
