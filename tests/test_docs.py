"""The docs' variable tables are the variable tables."""
from pathlib import Path

from wcr.fmi.variables import markdown_table

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_variable_table_matches_the_variable_table():
    text = README.read_text()
    begin, end = "<!-- variables:begin -->\n", "\n<!-- variables:end -->"
    embedded = text[text.index(begin) + len(begin):text.index(end)]
    assert embedded == markdown_table(), "refresh with: python -m wcr.fmi.variables"


def test_model_doc_parameter_table_matches_the_parameters():
    from wcr.physics.parameters import markdown_table as parameters_table
    text = (README.parent / "docs" / "model.md").read_text()
    begin, end = "<!-- parameters:begin -->\n", "\n<!-- parameters:end -->"
    assert text[text.index(begin) + len(begin):text.index(end)] == parameters_table()


def test_the_controllers_variable_tables_in_the_docs_match_the_variable_tables():
    from wcr.fmi.variables import DOC_TABLES, embedded_tables
    for doc, tables in DOC_TABLES.items():
        text = (README.parent / doc).read_text()
        assert embedded_tables(text, tables) == text, f"refresh {doc} with: python -m wcr.fmi.variables"
