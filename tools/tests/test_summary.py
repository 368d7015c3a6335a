import math

import pytest
from evaluation.summary import check_row, markdown, read_csv, stage_line, stage_seconds, summarize, write_csv


def ok(mesh, method, cd, faces=100, bucket="100-499"):
    return {
        "id": mesh,
        "pack": "p",
        "bucket": bucket,
        "gt_faces": faces,
        "gt_verts": faces // 2,
        "method": method,
        "status": "ok",
        "cd": cd,
        "hd": 10 * cd,
        "ecd": 2 * cd,
        "nc": 0.5,
        "verts": 60,
        "faces": 110,
        "seconds": 1.5,
        "error": None,
    }


def failed(mesh, method, faces=100, bucket="100-499", status="failed"):
    r = ok(mesh, method, 0.0, faces, bucket)
    r.update({m: None for m in ("cd", "hd", "ecd", "nc", "verts", "faces", "seconds")})
    r.update(status=status, error="it broke")
    return r


def rows():
    return [
        ok("a", "bpa", 0.01),
        ok("b", "bpa", 0.02),
        ok("c", "bpa", 0.06, faces=1200, bucket="1000-1999"),
        ok("a", "poisson", 0.03),
        failed("b", "poisson"),
        ok("c", "poisson", 0.05, faces=1200, bucket="1000-1999"),
        failed("a", "ours", status="unavailable"),
        failed("b", "ours", status="unavailable"),
        failed("c", "ours", faces=1200, bucket="1000-1999", status="unavailable"),
    ]


def test_summary_counts_failures_and_averages_the_rest():
    s = summarize(rows(), ["ours", "poisson", "bpa"])
    bpa = s["methods"]["bpa"]["overall"]
    assert (bpa["meshes"], bpa["ok"], bpa["failures"]) == (3, 3, 0)
    assert bpa["mean"]["cd"] == pytest.approx(0.03)
    assert bpa["median"]["cd"] == pytest.approx(0.02)
    assert bpa["mean"]["hd"] == pytest.approx(0.3)
    assert bpa["mean"]["seconds"] == pytest.approx(1.5)
    poisson = s["methods"]["poisson"]["overall"]
    assert (poisson["meshes"], poisson["ok"], poisson["failures"]) == (3, 2, 1)
    assert poisson["mean"]["cd"] == pytest.approx(0.04)
    assert poisson["median"]["cd"] == pytest.approx(0.04)
    # a and c are the meshes every available method got.
    assert s["common_meshes"] == 2
    assert s["methods"]["bpa"]["common"]["mean"]["cd"] == pytest.approx(0.035)
    buckets = s["methods"]["poisson"]["buckets"]
    assert list(buckets) == ["100-499", "1000-1999"]
    assert (buckets["100-499"]["meshes"], buckets["100-499"]["failures"]) == (2, 1)
    assert buckets["1000-1999"]["mean"]["cd"] == pytest.approx(0.05)
    assert s["methods"]["ours"] == {"status": "unavailable", "reason": "it broke"}
    gt = s["ground_truth"]
    assert gt["meshes"] == 3
    assert gt["mean_faces"] == pytest.approx((100 + 100 + 1200) / 3)
    assert gt["buckets"] == {"100-499": 2, "1000-1999": 1}


def test_a_method_with_only_failures_has_no_means():
    s = summarize([failed("a", "bpa")], ["bpa"])
    o = s["methods"]["bpa"]["overall"]
    assert (o["ok"], o["failures"], o["mean"]["cd"], o["median"]["nc"]) == (0, 1, None, None)
    assert "| bpa | 1 | 1 | - (-) |" in markdown(s, ["bpa"])


def test_no_common_meshes_says_so():
    s = summarize([ok("a", "bpa", 0.1), failed("a", "poisson")], ["poisson", "bpa"])
    assert s["common_meshes"] == 0
    assert "No mesh has results from every method." in markdown(s, ["poisson", "bpa"])


def test_rows_are_checked():
    bad = ok("a", "bpa", math.nan)
    with pytest.raises(ValueError, match="cd"):
        check_row(bad)
    no_reason = failed("a", "bpa")
    no_reason["error"] = ""
    with pytest.raises(ValueError, match="needs an error"):
        check_row(no_reason)
    with pytest.raises(ValueError, match="not asked for"):
        summarize([ok("a", "bpa", 0.1)], ["poisson"])


def test_markdown_has_every_table():
    s = summarize(rows(), ["ours", "poisson", "bpa"])
    md = markdown(s, ["ours", "poisson", "bpa"])
    assert (
        "| poisson | 3 | 1 | 0.0400 (0.0400) | 0.4000 (0.4000) | 0.0800 (0.0800) | 0.500 (0.500) | 60 (60) | 110 (110) |"
        in md
    )
    assert "On the 2 meshes where every method succeeded" in md
    assert "| 1000-1999 | bpa | 1 | 0 | 0.0600 (0.0600) |" in md
    assert "- `ours`: unavailable (it broke)" in md


def test_csv_round_trip(tmp_path):
    path = tmp_path / "table.csv"
    write_csv(path, rows())
    back = read_csv(path)
    assert len(back) == 9
    assert back[0]["cd"] == pytest.approx(0.01) and back[0]["faces"] == 110
    assert back[4]["status"] == "failed" and back[4]["cd"] is None and back[4]["error"] == "it broke"
    s1 = summarize(rows(), ["ours", "poisson", "bpa"])
    assert summarize(back, ["ours", "poisson", "bpa"]) == s1


def test_an_undefined_normal_consistency_keeps_the_row():
    soup = ok("b", "bpa", 0.04) | {"nc": None}
    check_row(soup)
    s = summarize([ok("a", "bpa", 0.02), soup], ["bpa"])["methods"]["bpa"]["overall"]
    assert (s["ok"], s["failures"]) == (2, 0)
    assert s["mean"]["cd"] == pytest.approx(0.03)
    assert s["mean"]["nc"] == pytest.approx(0.5)  # over the rows where it is defined
    with pytest.raises(ValueError):
        check_row(ok("c", "bpa", 0.01) | {"cd": None})


def test_stage_seconds_average_the_reports():
    reports = [
        {"load_s": 0.5, "total_s": 1.0, "stage_s": {"vertices": 0.2, "topology": 0.3}},
        {"load_s": 0.7, "total_s": 2.0, "stage_s": {"vertices": 0.4, "topology": 0.9}},
    ]
    t = stage_seconds(reports)
    assert t["meshes"] == 2 and t["load_s"] == pytest.approx(0.6) and t["total_s"] == pytest.approx(1.5)
    assert t["stage_s"] == {"topology": pytest.approx(0.6), "vertices": pytest.approx(0.3)}
    line = stage_line(t)
    assert "bundle load 0.600 s, then 0.900 s" in line and "topology 0.600 s" in line
    assert stage_seconds([]) == {"meshes": 0}
    assert "no mesh" in stage_line({"meshes": 0})
