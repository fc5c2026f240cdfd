"""Two faults files of measure_faults.py (one network, the same 40 test scans), side by side.

    python experiments/shape_decoder/compare_faults.py BASE_LABEL CAND_LABEL [column=shape]

Reads faults_BASE_LABEL.json and faults_CAND_LABEL.json beside this file and prints, per
fault and severity, the affected keypoints' RMSE (all keypoints on a clean scan) of the
`column` extraction in each, and the ratio to the same keypoints' clean RMSE with its
95 % interval where the file has one: a markdown table.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent


def rows(label: str, column: str) -> dict:
    data = json.loads((HERE / f"faults_{label}.json").read_text())
    return {(r["fault"], r["severity"]): r for r in data[column]}


def cell(r: dict) -> str:
    if r["fault"] == "clean":
        return f"{r['rmse_all_cm']:.2f}"
    out = f"{r['rmse_affected_cm']:.2f}"
    ratio = r.get("ratio_affected", r["rmse_affected_cm"] / r["rmse_affected_clean_cm"])
    lo, hi = r.get("ratio_affected_low"), r.get("ratio_affected_high")
    out += f" (x{ratio:.2f}" + (f" [{lo:.2f}, {hi:.2f}])" if lo is not None else ")")
    return out


def main(base: str, cand: str, column: str = "shape") -> None:
    a, b = rows(base, column), rows(cand, column)
    print(f"| fault | {base} | {cand} |")
    print("|---|---|---|")
    for key in a:
        if key in b:
            print(f"| {key[0]} {key[1] if key[1] != '-' else ''} | {cell(a[key])} | {cell(b[key])} |")


if __name__ == "__main__":
    pos = [x for x in sys.argv[1:] if "=" not in x]
    kw = dict(x.split("=", 1) for x in sys.argv[1:] if "=" in x)
    main(pos[0], pos[1], kw.get("column", "shape"))
