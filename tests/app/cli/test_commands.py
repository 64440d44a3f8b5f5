"""The command line registers every subcommand, evaluate included (no optional import hides it)."""

from __future__ import annotations

import pytest

from app.cli import build_parser


def test_every_subcommand_is_registered():
    parser = build_parser()
    for argv in (["serve"], ["worker"], ["migrate"], ["prune"], ["demo"], ["evaluate", "--json"]):
        assert callable(parser.parse_args(argv).func), argv


def test_unknown_subcommand_is_an_error(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["fly"])
    assert exc.value.code == 2


def test_family_table_fits_a_narrow_terminal():
    from rich.console import Console

    from app.cli.evaluate import family_table

    scores = {"in_alpha": 0.96, "coverage90": 0.28, "early_miss90": 0.125, "steadiness90": 0.032,
              "error_median": -0.012, "abs_error90": 0.05}
    row = {"name": "type202-01", "wear_mode": "combined", "moving_fraction": 0.59, "sample_period_s": 0.1,
           "nominal_speed_rad_s": 1.11, "eol_true_s": 6948.0, **scores, "rel_width90": 0.23,
           "interval_scale_needed90": 0.61, "convergence_fraction": None, "converged_in_alpha": 0.965,
           "paper": scores}
    summary = {"types": [row], "worst": {**row, "paper": scores}, "median": {**row, "paper": scores},
               "coverage_band": {"types": 1, "in_band": 0, "above": 0, "below": 1, "calibrated_in_band": 0.62}}
    for width in (80, 200):
        console = Console(width=width, record=True)
        console.print(family_table(summary, 202))
        text = console.export_text()
        assert max(len(line) for line in text.splitlines()) <= width
        if width >= 200:  # wide enough that no cell wraps
            assert "type202-0" in text and "0.960" in text and "[0.280]" in text and "never" in text
            assert " 0.61 " in text
            assert "inside 85-95%: 0 of 1 types (0 above, 1 below)" in text and ": 0.6 of 1" in text
            assert "0.125 [0.125]" in text


def test_later_lives_table_shows_each_lives_scale_and_coverage():
    from rich.console import Console

    from app.cli.evaluate import later_lives_table

    summary = {"types": [{"name": "type202-02", "coverage90": 1.0, "later_lives": [
                   {"lives_interval_scale": 0.465, "coverage90": 0.833, "early_miss90": 0.014},
                   {"lives_interval_scale": 0.55, "coverage90": 0.917, "early_miss90": 0.0}]}],
               "coverage_band": {"types": 1, "in_band": 0, "above": 1, "below": 0},
               "later_lives": {"lives": 2, "in_band": 1, "above": 0, "below": 1, "coverage90_lowest": 0.833}}
    console = Console(width=200, record=True)
    console.print(later_lives_table(summary))
    text = console.export_text()
    assert "0.47 -> 0.833 (0.014), 0.55 -> 0.917 (0.000)" in text
    words = " ".join(text.split())  # the caption wraps at the table's width
    assert "1 of 2 later lives (0 above, 1 below; lowest 0.833); first lives: 0 of 1 (1 above, 0 below)" in words


@pytest.mark.parametrize(("argv", "message"), [
    (["evaluate", "--family", "2", "--lives", "0"], "valve-health evaluate: argument --lives: must be at least 1, was 0"),
    (["evaluate", "--family", "2", "--lives", "two"], "valve-health evaluate: argument --lives: must be a whole number, was 'two'"),
    (["evaluate", "--lives", "2"], "valve-health evaluate: --lives runs later lives of a family's types; give --family N"),
])
def test_lives_is_refused_in_one_line(argv, message):
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "app.cli", *argv], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip() == message and run.stdout == ""


def test_lives_coverage_plot_is_written(tmp_path):
    from app.cli.plots import plot_lives_coverage

    rows = [{"name": f"type9-0{i}", "coverage90": c, "later_lives": [{"coverage90": c - 0.05}, {"coverage90": 0.9}]}
            for i, c in enumerate((1.0, 0.97, 0.88), start=1)]
    summary = {"seed": 9, "types": rows, "coverage_band": {"types": 3, "in_band": 1, "above": 2, "below": 0},
               "later_lives": {"lives": 6, "in_band": 4, "above": 1, "below": 1}}
    path = plot_lives_coverage(summary, tmp_path / "family9" / "lives-coverage.png")
    assert path == tmp_path / "family9" / "lives-coverage.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
