"""The paper's set-ups (ngcart.paper.conditions, ngcart/examples/paper) and the three paper studies' --quick
modes (studies/indentation_speeds.py, sliding_load_support.py, convergence_indentation.py)."""
import glob
import json
import re
from pathlib import Path

import numpy as np
import pytest
from studies_support import load_study

from ngcart.experiment.files import load_experiment
from ngcart.io.tomlio import tomllib
from ngcart.paper import conditions as paper
from ngcart.physics.modelfile import load_model

pytestmark = pytest.mark.study

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- ngcart.paper.conditions

EXPECTED = {"A": (), "B": ("depth_modulus",), "C": ("depth_modulus", "strain_permeability"),
            "D": ("depth_modulus", "fibrils"),
            "E": ("depth_modulus", "strain_permeability", "fibrils")}


@pytest.mark.parametrize("cond", "ABCDE")
def test_conditions_have_exactly_their_effects(cond):
    model, spec = getattr(paper, f"condition_{cond}")()
    assert model.effect_names == EXPECTED[cond] == spec.effects
    assert model.kinematics == spec.kinematics == "finite"
    v = model.values
    assert (v["E"], v["nu"], v["k0"]) == (0.44, 0.125, 0.02943)
    assert set(v) == set(spec.parameters)
    assert ("depth_s" in v) == (cond != "A")
    assert ("M" in v) == (cond in "CE") and ("K" in v) == (cond in "DE")
    if cond != "A":
        assert v["depth_s"] == 1.0 and v["depth_a"] == 0.462 and v["depth_b"] == 6.53
    if cond in "CE":
        assert (v["M"], v["e0"]) == (38.0, 4.0)
    if cond in "DE":
        assert v["K"] == 3.5
        fib = next(e for e in model.effects if e.name == "fibrils")
        assert fib.directions == ("x", "y")          # horizontal and vertical, no hoop
        assert spec.options == {"fibrils": {"directions": ["x", "y"]}}
    else:
        assert spec.options == {}


def test_unknown_condition():
    with pytest.raises(ValueError, match="ABCDE|A, B"):
        paper.condition("F")


@pytest.mark.parametrize("cond", "ABCDE")
def test_example_models_load_and_equal_the_builders(cond):
    spec = paper.condition_spec(cond)
    loaded = load_model(paper.example_files()[f"model_{cond}"])
    assert loaded.kinematics == spec.kinematics
    assert loaded.effects == spec.effects
    assert loaded.parameters == spec.parameters            # exactly, every catalog parameter
    assert loaded.options == spec.options
    assert loaded.free is None


@pytest.mark.parametrize("name, build", [
    ("speeds", lambda: paper.speeds_experiment()),
    ("sliding_stationary", lambda: paper.sliding_experiment(False)),
    ("sliding_moving", lambda: paper.sliding_experiment(True))])
def test_example_experiments_load_and_equal_the_builders(name, build):
    exp = build()
    loaded = load_experiment(paper.example_files()[name])
    assert loaded.name == exp.name
    assert loaded.specimen == exp.specimen and loaded.test == exp.test
    assert loaded.noise == exp.noise
    assert loaded.runs == exp.runs                          # histories and slide paths exactly


def test_examples_are_package_data():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = cfg["tool"]["setuptools"]["package-data"]["ngcart"]
    shipped = set()
    for pat in patterns:
        shipped |= {Path(p).resolve() for p in glob.glob(str(ROOT / "ngcart" / pat), recursive=True)}
    files = paper.example_files().values()
    assert len(files) == 8
    for f in files:
        assert f.is_file() and f.resolve() in shipped, f


def test_speeds_experiment():
    exp = paper.speeds_experiment()
    assert exp.test.control == "displacement" and exp.specimen.width == 10.0
    assert exp.specimen.thickness == 1.5 and exp.specimen.extra["indenter_radius"] == 5.0
    assert exp.test.option("seepage") == 1.0
    for run, ramp in zip(exp.runs, (2.0, 5.0, 10.0)):
        h = run.history
        assert list(h.times) == [0.0, ramp, 180.0] and list(h.values) == [0.0, 0.15, 0.15]
        assert run.slide is None
    # 5, 2, 1 % of the thickness per second
    rates = [100 * r.history.values[1] / 1.5 / r.history.times[1] for r in exp.runs]
    assert np.allclose(rates, [5, 2, 1])


def test_sliding_experiments():
    st, mv = paper.sliding_experiment(False), paper.sliding_experiment(True)
    for exp in (st, mv):
        assert exp.test.control == "force" and exp.specimen.width == 25.0
        h = exp.runs[0].history
        assert list(h.times) == [0.0, 1.0, 93.0] and list(h.values) == [0.0, 0.5, 0.5]
    assert st.runs[0].slide is None
    path = mv.runs[0].slide
    assert path.extent == (-4.0, 4.0) and path.max_speed == 4.0
    assert path(1.0) == 0.0 and path(2.0) == 4.0 and path(4.0) == -4.0
    # 23 cycles of 4 s: at t = 93 s ("92 s" after the ramp) back at the centre, moving right
    assert path(93.0) == 0.0 and path.velocity(92.5) == 4.0 and path.times[-1] == 93.0
    crossings = np.sum(np.diff(np.sign(path(np.arange(1.25, 93, 0.5)))) < 0)   # +A -> -A
    assert crossings == 23
    short = paper.sliding_experiment(True, cycles=2, t_end=6.0)
    assert short.runs[0].history.t_end == 6.0 and short.runs[0].slide.times[-1] == 9.0


# ----------------------------------------------------------------------------- studies

def _table(text, header_start):
    """Rows (lists of cells) of the markdown table whose header starts with ``header_start``."""
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(header_start))
    rows = []
    for ln in lines[i + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    return lines[i], rows


def test_indentation_speeds_quick(tmp_path, capsys):
    study = load_study("indentation_speeds")
    assert study.main(["--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    head, rows = _table(out, "| ramp [s]")
    assert "peak force [N/mm]" in head and "W_p/W at peak [-]" in head
    assert [float(r[0]) for r in rows] == [2.0, 5.0, 10.0]
    peak = [float(r[2]) for r in rows]
    t_peak = [float(r[3]) for r in rows]
    end = [float(r[4]) for r in rows]
    fls = [float(r[6]) for r in rows]
    assert peak[0] > peak[1] > peak[2] > 0          # the faster ramp, the higher the peak
    assert np.allclose(t_peak, [2.0, 5.0, 10.0], rtol=0.05)   # peak at the end of the ramp
    assert all(e < p for e, p in zip(end, peak))    # relaxation during the hold
    assert all(0 < f < 1 for f in fls)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["parameters"]["E"] == {"value": 0.44, "unit": "MPa"}
    assert summary["parameters"]["k0"]["unit"] == "mm^4/(N*s)"
    assert summary["units"]["peak_force"] == "N/mm" and len(summary["runs"]) == 3
    assert (tmp_path / "force.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "curves.csv").read_text().startswith("run,time [s]")
    # a second call reuses the cached runs
    assert study.main(["--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.count("cached") == 3


def _claims_from_numbers(fls1, stat, slide):
    a = fls1["B"] > fls1["A"] and fls1["D"] > fls1["B"]
    b = min(stat["C"], stat["E"]) > max(stat["A"], stat["B"], stat["D"])
    gain = {c: slide[c] - stat[c] for c in stat}
    c = all(gain[k] > 0 for k in "ABDE") and gain["C"] <= 0 and gain["D"] == max(gain.values())
    d = stat["E"] == max(stat.values()) and slide["E"] == max(slide.values())
    return {"a": a, "b": b, "c": c, "d": d}


def test_claims_logic():
    study = load_study("sliding_load_support")

    def res(fls1, stat, slide):
        mk = lambda f1, fe: {"summary": {"ramp_end": {"fls": f1}, "end": {"fls": fe}}}  # noqa: E731
        out = {}
        for c in "ABCDE":
            out[(c, "stationary")] = mk(fls1[c], stat[c])
            out[(c, "sliding")] = mk(fls1[c], slide[c])
        return out

    # the paper's pattern: every claim holds
    fls1 = dict(A=0.6, B=0.7, C=0.7, D=0.8, E=0.85)
    stat = dict(A=0.3, B=0.35, C=0.6, D=0.4, E=0.7)
    slide = dict(A=0.4, B=0.5, C=0.55, D=0.8, E=0.9)
    cl = {c["claim"]: c["holds"] for c in study.claims(res(fls1, stat, slide))}
    assert cl == {"a": True, "b": True, "c": True, "d": True}
    # and each one can fail
    cl = {c["claim"]: c["holds"] for c in study.claims(res(
        dict(fls1, D=0.65), dict(stat, C=0.3), dict(slide, C=0.7, E=0.75), ))}
    assert cl == {"a": False, "b": False, "c": False, "d": False}
    missing = study.claims({k: v for k, v in res(fls1, stat, slide).items() if k[1] != "sliding"})
    assert [c["holds"] for c in missing] == [True, True, None, None]
    # a failed slide of B: (c) and (d) are read over the others and say what is missing
    no_b = study.claims({k: v for k, v in res(fls1, stat, slide).items() if k != ("B", "sliding")})
    assert [c["holds"] for c in no_b] == [True, True, True, True]
    assert [c["missing"] for c in no_b] == [[], [], ["B"], ["B"]]
    no_b = study.claims({k: v for k, v in res(fls1, stat, dict(slide, E=0.79, C=0.7)).items()
                         if k != ("B", "sliding")})
    assert [c["holds"] for c in no_b][2:] == [False, False]
    # a comparison within the resolution leaves its claim unresolved (and printed so); one that
    # fails beyond it decides the claim
    tie = study.claims(res(fls1, stat, dict(slide, E=slide["D"] + 1e-4)))
    assert tie[3]["holds"] is True and tie[3]["resolved"] is False
    assert tie[3]["margin"] == pytest.approx(1e-4)
    assert [c["resolved"] for c in tie[:3]] == [True, True, True]
    lines = []
    study.print_claims(tie, out=lines.append)
    assert "| unresolved (leans yes: margin 0.0001 < resolution 0.003) |" in lines[-1]
    assert "| yes |" in lines[-2]
    lost = study.claims(res(fls1, dict(stat, E=stat["C"] - 0.05), dict(slide, E=slide["D"] + 1e-4)))
    assert lost[3]["holds"] is False and lost[3]["resolved"] is True


def test_sliding_load_support_quick_one_condition(tmp_path, capsys):
    """--quick for condition A (two runs of the device): tables, figures, JSON, cache."""
    study = load_study("sliding_load_support")
    assert study.main(["--quick", "--no-progress", "--conditions", "A", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    head, rows = _table(out, "| cond |")
    cols = [c.strip() for c in head.strip().strip("|").split("|")]
    assert [r[0] for r in rows] == ["A"]
    stat = float(rows[0][next(k for k, c in enumerate(cols) if c.endswith("s stat"))])
    slide = float(rows[0][next(k for k, c in enumerate(cols) if c.endswith("s slide"))])
    fls1 = float(rows[0][cols.index("W_p/W 1 s")])
    assert 0 < stat < fls1 < 1 and 0 < slide < 1          # the stationary FLS decays after the ramp
    assert float(rows[0][cols.index("mu_eff stat")]) == pytest.approx(0.2 * (1 - stat), abs=2e-4)
    _, crow = _table(out, "| claim |")
    assert [r[2] for r in crow] == ["not run"] * 4          # B-E missing
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["units"]["fls_end"] == "-" and summary["units"]["W_end"] == "N/mm"
    assert summary["parameter_units"]["E"] == "MPa" and summary["settings_units"]["hf"] == "mm"
    assert [(r["condition"], r["mode"]) for r in summary["rows"]] == [("A", "sliding"),
                                                                      ("A", "stationary")]
    for name in ("fls_bars.png", "flow_fields.png", "surface_seepage.png", "fls_time.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG", name
    run = json.loads(next((tmp_path / "runs").glob("A_sliding_*.json")).read_text())
    snap = run["snapshots"][-1]
    assert snap["time"] == pytest.approx(run["summary"]["end"]["time"]) == 1.5
    assert snap["indenter_x"] == pytest.approx(2.0)         # 0.5 s at 4 mm/s
    assert len(snap["grid"]["wx"]) == len(snap["grid"]["x"]) > 100
    assert 1 in snap["surface"]["sealed"] and 0 in snap["surface"]["sealed"]
    assert (tmp_path / "summary.csv").read_text().startswith("condition,mode,fls_ramp_end [-]")
    assert study.main(["--quick", "--no-progress", "--conditions", "A", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.count("cached") == 2     # finished runs are not recomputed


def test_sliding_study_runs_in_worker_processes_as_serially(tmp_path, capsys):
    """--workers 2 solves the independent runs in two worker processes (ngcart.loop.executor):
    the same summary rows as the serial study, bit for bit (wall times aside)."""
    study = load_study("sliding_load_support")
    rows = {}
    for name, extra in (("serial", []), ("workers", ["--workers", "2"])):
        assert study.main(["--quick", "--no-progress", "--conditions", "A", "--t-end", "1.2",
                           "--out", str(tmp_path / name), *extra]) == 0
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        rows[name] = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in summary["rows"]]
    capsys.readouterr()
    assert len(rows["serial"]) == 2 and rows["serial"] == rows["workers"]


def test_study_executor_choices():
    from ngcart.io.errors import InputError
    from ngcart.loop.executor import ProcessExecutor, SerialExecutor, study_executor
    assert type(study_executor(1)) is SerialExecutor
    ex = study_executor(3)
    assert isinstance(ex, ProcessExecutor) and ex.workers == 3
    ex.close()
    with pytest.raises(InputError, match="--workers 0"):
        study_executor(0)


@pytest.mark.slow
def test_sliding_load_support_quick(tmp_path, capsys):
    """--quick for all conditions (ten runs of the device, minutes with the current solver)."""
    study = load_study("sliding_load_support")
    assert study.main(["--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    head, rows = _table(out, "| cond |")
    cols = head.strip().strip("|").split("|")
    cols = [c.strip() for c in cols]
    assert [r[0] for r in rows] == list("ABCDE")
    i1 = cols.index("W_p/W 1 s")
    ist = next(k for k, c in enumerate(cols) if c.startswith("W_p/W") and c.endswith("stat"))
    isl = next(k for k, c in enumerate(cols) if c.startswith("W_p/W") and c.endswith("slide"))
    imu = cols.index("mu_eff stat")
    num = lambda k: {r[0]: float(r[k]) for r in rows}  # noqa: E731
    fls1, stat, slide = num(i1), num(ist), num(isl)
    for d in (fls1, stat, slide):
        assert all(0 < v < 1 for v in d.values())
    # mu_eff = 0.2 (1 - W_p/W) next to each FLS
    for r in rows:
        assert float(r[imu]) == pytest.approx(0.2 * (1 - float(r[ist])), abs=2e-4)
    # the claims table: four claims, booleans that follow from the printed numbers
    _, crow = _table(out, "| claim |")
    assert [r[0] for r in crow] == ["(a)", "(b)", "(c)", "(d)"]
    printed = {r[0][1]: r[2] for r in crow}
    leans = {k: re.fullmatch(r"unresolved \(leans (yes|NO): margin \S+ < resolution 0.003\)", v)
             for k, v in printed.items()}
    printed = {k: m.group(1) if m else v for (k, v), m in zip(printed.items(), leans.values())}
    assert set(printed.values()) <= {"yes", "NO"}
    expect = _claims_from_numbers(fls1, stat, slide)
    for k, v in expect.items():
        assert printed[k] == ("yes" if v else "NO"), (k, fls1, stat, slide)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["units"]["fls_end"] == "-" and summary["units"]["W_end"] == "N/mm"
    assert summary["parameter_units"]["K"] == "MPa" and summary["parameters"]["E"]["M"] == 38.0
    assert len(summary["rows"]) == 10 and len(summary["claims"]) == 4
    for name in ("fls_bars.png", "flow_fields.png", "surface_seepage.png", "fls_time.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG", name


def test_sliding_study_resumes_a_killed_run(tmp_path, capsys, monkeypatch):
    """A run stopped after some steps continues from its checkpoint and gives the same table."""
    study = load_study("sliding_load_support")
    from ngcart.fem import longrun
    settings = dict(study.QUICK, t_end=1.5)
    ref = study.run_case("A", "stationary", settings, tmp_path / "ref", progress=False)
    real = longrun.run_long

    def killed(*a, **kw):
        return real(*a, **dict(kw, checkpoint_steps=10, stop_after_steps=15))

    monkeypatch.setattr(longrun, "run_long", killed)
    with pytest.raises(KeyboardInterrupt):
        study.run_case("A", "stationary", settings, tmp_path / "kill", progress=False)
    monkeypatch.setattr(longrun, "run_long",
                        lambda *a, **kw: real(*a, **dict(kw, checkpoint_steps=10)))
    res = study.run_case("A", "stationary", settings, tmp_path / "kill", resume=True,
                         progress=False)
    assert res["resumed"] is True
    assert res["summary"]["end"]["fls"] == pytest.approx(ref["summary"]["end"]["fls"], rel=1e-8)
    assert len(res["table"]["time"]) == len(ref["table"]["time"])


@pytest.mark.slow
def test_convergence_indentation_quick(tmp_path, capsys):
    """--quick, both cases (twelve runs of the device, minutes with the current solver)."""
    study = load_study("convergence_indentation")
    assert study.main(["--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["units"]["peak_force"] == "N/mm" and summary["units"]["hf"] == "mm"
    for case, qs in (("stationary", ("peak_force", "fls_at_peak")), ("sliding", ("fls_end",))):
        sw = summary["cases"][case]["sweeps"]
        assert set(sw) == {"hf", "order", "rtol"}
        assert f"### {case}: sweep of hf" in out
        for q in qs:
            an = sw["hf"]["analysis"][q]
            assert an["levels"] == sorted(an["levels"], reverse=True)
            # the errors against the reference shrink toward the finest level
            err = an["errors"]
            assert err[0] > err[1] >= err[2], (case, q, an)
            assert an["reference_kind"] in ("Richardson", "finest")
        fls = sw["hf"]["analysis"][qs[-1]]["values"]
        assert all(0 < v < 1 for v in fls)
    # printed values are the stored ones
    _, rows = _table(out, "| hf | dofs")
    assert float(rows[0][4].split()[0]) == pytest.approx(
        summary["cases"]["stationary"]["sweeps"]["hf"]["analysis"]["peak_force"]["values"][0], rel=1e-4)


def test_convergence_indentation_quick_rtol(tmp_path, capsys):
    """A reduced --quick: the stationary case's time-tolerance sweep on one coarse mesh."""
    study = load_study("convergence_indentation")
    assert study.main(["--quick", "--cases", "stationary", "--hf-levels", "0.35", "--orders", "1",
                       "--rtols", "0.01,0.003,0.001", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["units"]["rtol"] == "-" and summary["units"]["peak_force"] == "N/mm"
    an = summary["cases"]["stationary"]["sweeps"]["rtol"]["analysis"]
    for q in ("peak_force", "fls_at_peak", "final_force"):
        assert an[q]["levels"] == [0.01, 0.003, 0.001]
        # the time error at rtol <= 1e-2 is below 0.5 % (measured <= 0.15 %; not monotone in rtol
        # at this level: the peak sits on the ramp's end, a breakpoint the stepper lands on)
        assert max(an[q]["errors"]) < 5e-3, (q, an[q])
        # 1 % reached at every level: the finest within 1 % of the one before, or (where the
        # differences are monotone) Richardson's rtol for 1 % looser than the loosest level
        need = an[q]["x_for_1pct"]
        assert (an[q]["x_for_1pct_text"] == "finest within 1 % of previous"
                or (need is not None and need >= 0.01)), (q, an[q])
        assert an[q]["reference_kind"] in ("Richardson", "finest")
    assert 0.5 < an["fls_at_peak"]["values"][-1] < 1.05
    _, rows = _table(out, "| rtol | dofs")
    assert [float(r[0]) for r in rows[:3]] == [0.01, 0.003, 0.001]
    assert float(rows[2][4].split()[0]) == pytest.approx(an["peak_force"]["values"][2], rel=1e-4)
    assert rows[-1][0] == "**rtol for 1 %**"


def test_richardson():
    study = load_study("convergence_indentation")
    h = [0.4, 0.2, 0.1]
    q = [2 + 3 * x ** 2 for x in h]
    ref, p, C = study.richardson(h, q)
    assert ref == pytest.approx(2) and p == pytest.approx(2) and C == pytest.approx(3)
    an = study.analyse(h, q)
    assert an["x_for_1pct"] == pytest.approx((0.01 * 2 / 3) ** 0.5)
    assert study.richardson(h, [1.0, 1.2, 1.1]) is None      # not monotone: finest is the reference
    assert study.analyse(h, [1.0, 1.2, 1.1])["reference_kind"] == "finest"
