"""Every sample recording of the real data (tests/data/realdata, else ../shared/realdata), with the reading options it needs.

One list shared by the pinned-detection test and the script that writes its fixture
(``python -m tests.realdata_cases`` compares, ``--write`` rewrites), so both read each file exactly the same way.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from calib_engine.support.errors import CalibrationError, InputError
from calib_engine.pipeline import CalibrateOptions, calibrate_poses, detect
from calib_engine.sessions.reader import read_session

IMU_TK_G = 9.81744
FIXTURE = Path(__file__).parent / "fixtures" / "realdata_detections.json"


def cases() -> dict[str, tuple[str, dict, dict]]:
    """name -> (path relative to realdata, read_session keywords, CalibrateOptions keywords)."""
    out = {
        "xsens": ("imu_tk/xsens_acc.mat", {"units": "counts", "gravity": IMU_TK_G},
                  {"nominal_offset": (32768, 32768, 32768)}),
        "ferraris": ("imucal/example_ferraris_session.csv",
                     {"columns": ("acc_x", "acc_y", "acc_z"), "units": "m/s^2", "rate_hz": 102.4}, {}),
        "imucal_annotated": ("imucal/annotated_session.csv",
                             {"columns": ("acc_x", "acc_y", "acc_z"), "units": "counts", "lsb_per_g": 2048,
                              "rate_hz": 204.8, "time_column": False}, {}),
        "lis3dh_phone": ("hassan2020/lis3dh_phone_raw_mps2.csv", {"units": "m/s^2", "rate_hz": 100.0}, {}),
    }
    for i in (1, 2, 3, 4):
        out[f"gom{i}"] = (f"getovermassif_imu_tk/data{i}/acc_data.txt", {"units": "m/s^2", "gravity": IMU_TK_G}, {})
    for i in (1, 2, 3):
        out[f"chk{i}"] = (f"changhyeonkim93_staticposes/imu_good{i}.txt", {"units": "m/s^2", "gravity": 9.79871}, {})
    for name in ("Nexus5_d1", "Nexus5_d2", "Nexus5_d3", "Nexus5_d4", "iPhone4S_d2", "iPhone4S_d3",
                 "iPhone4S_d4", "iPhone5_d3"):
        out[f"tyrex_{name}"] = (f"tyrex_smartphones/calib_acc_{name}/accelerometer.txt", {}, {})
    # one timestamp of this phone log goes back by 0.9 s: read it by row at its median rate
    out["tyrex_Nexus5_d4"][1].update(time_column=False, rate_hz=198.594)
    return out


def run_case(realdata: Path, name: str) -> dict:
    """Detection (sample ranges, multiplier) and calibration (parameters, sigma, chi2) of one file."""
    rel, read_kw, opt_kw = cases()[name]
    try:
        rec = read_session(realdata / rel, **read_kw)
    except InputError as e:
        return {"file": rel, "unreadable": str(e).split(": ")[2] if str(e).count(": ") >= 2 else str(e)}
    opts = CalibrateOptions(**opt_kw)
    det = detect(rec, opts)
    out = {
        "file": rel,
        "rests": [[int(p.i_start), int(p.i_end)] for p in det.poses],
        "multiplier": det.multiplier,
    }
    try:
        cal = calibrate_poses(det.poses, rec.units, rec.lsb_per_g, rec.gravity, opts)
    except CalibrationError as e:
        out["refused"] = str(e).split(":")[0]
        return out
    out["params"] = {k: float(v) for k, v in cal.params("symmetric").items()}
    out["sigma"] = {k: float(v) for k, v in cal.sigma("symmetric").items()}
    out["chi2_dof"] = float(cal.quality["chi2_dof"])
    out["passed"] = bool(cal.passed)
    return out


def main(argv: list[str]) -> int:
    """Print today's results; with --write, rewrite the fixture from them (deliberately: say in
    the commit what moved and by how much)."""
    write = "--write" in argv
    argv = [a for a in argv if a != "--write"]
    if argv:
        realdata = Path(argv[0])
    else:
        from tests.conftest import REALDATA as realdata  # the shipped copy first, then ../shared/realdata
    data = {name: run_case(realdata, name) for name in cases()}
    if write:
        FIXTURE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    pinned = json.loads(FIXTURE.read_text())
    for name, d in data.items():
        if "unreadable" in d:
            print(f"{name:22s} unreadable: {d['unreadable']}")
            continue
        p = pinned.get(name, {})
        moved = ""
        if "params" in d and "params" in p:
            moved = f"  moved {max(abs(d['params'][k] - v) / p['sigma'][k] for k, v in p['params'].items()):.3f} sigma"
        same = "same rests" if d.get("rests") == p.get("rests") else f"rests changed (pinned {len(p.get('rests', []))})"
        print(f"{name:22s} {same:24s}{moved:20s} rests {len(d['rests']):4d}  chi2/dof {d.get('chi2_dof', float('nan')):8.3f}  "
              f"{'refused: ' + d['refused'] if 'refused' in d else ('passed' if d['passed'] else 'gate failed')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
