"""The findings page keeps a report's words and tables, and leaves out its pictures and file links."""

from __future__ import annotations

from benchmarks import findings


def test_images_and_file_links_go_tables_and_headings_stay():
    report = ("# Reproduction report\n\n![Fig. 3](fig3.png)\n\n## TID reduces entropy fastest\n\n"
              "| claim | verdict |\n|---|---|\n| TID fastest | **holds** |\n\n"
              "See [the data](results/manifest.json) and [the paper](https://example.org/p.pdf).\n")
    out = findings.strip(report)
    assert "![" not in out and "fig3.png" not in out
    assert "## Reproduction report" in out and "### TID reduces entropy fastest" in out
    assert "| TID fastest | **holds** |" in out
    assert "See the data and [the paper](https://example.org/p.pdf)." in out


def test_no_report_is_one_line_and_exit_2(tmp_path, capsys):
    assert findings.main([str(tmp_path / "REPORT.md")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such report" in err
