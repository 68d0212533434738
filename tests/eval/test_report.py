from gr_jax.eval.report import format_table


def test_markdown_and_csv():
    rows = [{"seq": "a", "abs_rel": 0.12345, "n": 3}, {"seq": "b", "abs_rel": None}]
    md = format_table(rows)
    assert md.splitlines()[0] == "| seq | abs_rel | n |"
    assert "| a | 0.123 | 3 |" in md and "| b | - | - |" in md
    csv = format_table(rows, fmt="csv")
    assert csv.splitlines() == ["seq,abs_rel,n", "a,0.12345,3", "b,,"]
