"""The benchmark's table code (bench/): README region, per-kind statistics, stage parsing."""
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))

import readme_table
import run as bench_run


def row(kind, mesh, method, f1, cd1, bnd, wall, batch="b1", nm=0, stages=None):
    r = {"kind": kind, "mesh": mesh, "method": method, "status": "ok", "points": 10_000, "batch": batch,
         "f1": f1, "cd1": cd1, "boundary_edges_pct": bnd, "non_manifold_edges": nm, "wall_s": wall,
         "peak_rss_mib": 100.0}
    if stages is not None:
        r["stages_s"] = stages
    return r


def latest_of(rows):
    return {(r["kind"], r["mesh"], r["method"]): r for r in rows}


def test_replace_region_keeps_everything_outside_the_markers():
    text = "# title\n\nintro\n<!-- results:begin -->\nold table\n<!-- results:end -->\n\n## Layout\nrest\n"
    new = readme_table.replace_region(text, "new table\n")
    assert new == "# title\n\nintro\n<!-- results:begin -->\nnew table\n<!-- results:end -->\n\n## Layout\nrest\n"
    assert readme_table.replace_region(new, "new table") == new  # idempotent


@pytest.mark.parametrize("text", ["no markers\n", "<!-- results:end -->\n<!-- results:begin -->\n",
                                  "<!-- results:begin -->\n<!-- results:begin -->\n<!-- results:end -->\n"])
def test_replace_region_refuses_missing_or_broken_markers(text):
    with pytest.raises(ValueError):
        readme_table.replace_region(text, "x")


def test_kind_stats_takes_medians_of_per_cloud_ratios_on_shared_clouds():
    rows = [row("uniform", "a", "circmesh", 0.8, 0.4, 10.0, 2.0, stages={"detect": 1.0, "assemble": 1.0}),
            row("uniform", "b", "circmesh", 0.9, 0.3, 20.0, 3.0, stages={"detect": 2.0, "assemble": 0.0}),
            row("uniform", "c", "circmesh", 0.5, 0.9, 30.0, 9.0),  # no AFSR row: left out
            row("uniform", "a", "afsr", 1.0, 0.2, 1.0, 1.0),
            row("uniform", "b", "afsr", 0.9, 0.3, 2.0, 1.0, batch="b2")]
    s = readme_table.kind_stats(latest_of(rows), "uniform")
    assert s["clouds"] == 2
    assert s["f1_x"] == pytest.approx((0.8 + 1.0) / 2)   # median of 0.8 and 1.0
    assert s["bnd"] == pytest.approx(15.0) and s["bnd_afsr"] == pytest.approx(1.5)
    assert s["wall_x"] == pytest.approx(2.0)             # only cloud a shares a batch with AFSR
    assert s["assembly_share"] == pytest.approx(1.0 / 4.0)
    assert readme_table.kind_stats(latest_of(rows), "ramp") is None


def test_weak_spots_follow_the_numbers():
    rows = [row("clean", "a", "circmesh", 0.93, 0.31, 1.0, 0.5),
            row("clean", "a", "afsr", 0.92, 0.31, 0.8, 1.0),
            row("uniform", "a", "circmesh", 0.80, 0.40, 18.0, 3.0, nm=2, stages={"detect": 1.0, "assemble": 2.0}),
            row("uniform", "a", "afsr", 1.00, 0.30, 1.0, 1.0)]
    latest = latest_of(rows)
    stats = [readme_table.kind_stats(latest, k) for k in ("clean", "uniform")]
    text = "\n".join(readme_table.weak_spots(stats))
    assert "uniform (18.00 % vs 1.00 %)" in text and "clean (" not in text.split("F1")[0]
    assert "F1 below AFSR's" in text and "uniform (0.800)" in text
    assert "uniform 2 (should be 0)" in text
    assert "uniform (3.00×)" in text and "67 %" in text
    assert "At most AFSR's wall time on clean (0.50×)" in text


def test_stage_seconds_reads_the_summary_line():
    err = ("circmesh: 10000 points (10000 used), 19876 triangles, 0 non-manifold edges, 12 boundary edges, "
           "3 holes filled, backend cpu; index 0.01s, knn 0.20s, detect 0.85s, assemble 1.50s, write 0.00s, "
           "read 0.01s (total 2.57s)\n12345\n")
    st = bench_run.stage_seconds(err)
    assert st == {"index": 0.01, "knn": 0.20, "detect": 0.85, "assemble": 1.50, "write": 0.0, "read": 0.01}
    assert bench_run.stage_seconds("no summary\n") == {}


def test_a_mean_decided_by_one_cloud_is_named():
    rows = [row("clean", m, "circmesh", 0.93, 0.31, 0.5, 1.0) for m in ("a", "b", "c")]
    rows += [row("clean", m, "afsr", 0.93, 0.30, 0.5, 1.0) for m in ("a", "b")]
    rows.append(row("clean", "c", "afsr", 0.70, 3.00, 0.5, 1.0))   # AFSR bridges one open patch
    s = readme_table.kind_stats(latest_of(rows), "clean")
    mesh, ours, theirs, rel = s["one_cloud"]["cd1"]
    assert (mesh, ours, theirs) == ("c", 0.31, 3.00) and rel == pytest.approx(0.01 / 0.30)
    assert s["one_cloud"]["f1"][0] == "c"
    assert "clean: mean CD1 decided by one cloud" in "\n".join(readme_table.weak_spots([s]))
    small = [r for r in rows if r["mesh"] != "c"] + [row("clean", "c", "afsr", 0.93, 0.309, 0.5, 1.0)]
    assert readme_table.kind_stats(latest_of(small), "clean")["one_cloud"]["cd1"] is None


def test_readme_results_region_is_what_the_committed_rows_give():
    """The README's results are generated (bench/readme_table.py), never edited by hand."""
    import report

    if not readme_table.ROWS.exists():
        pytest.skip("no bench/results/rows.jsonl")
    latest, _dev, info = report.load(readme_table.ROWS, readme_table.SHIPPED_MODEL)
    text = readme_table.README.read_text()
    assert readme_table.replace_region(text, readme_table.region(latest, info)) == text, \
        "README results region is stale: run python bench/readme_table.py"
