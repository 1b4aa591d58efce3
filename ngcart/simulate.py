"""Run the experiment's runs through the finite-element model."""
from __future__ import annotations

import time

from .model import Biphasic
from .results import RunResult
from .setups import MeshOptions, build_problem
from .solver.stepper import integrate


def as_model(model_or_spec) -> Biphasic:
    return model_or_spec if isinstance(model_or_spec, Biphasic) else Biphasic.from_spec(model_or_spec)


def simulate_run(problem, run, control: str, *, rtol: float = 1e-4, progress=None) -> RunResult:
    """One run: integrate the problem over the run's drive history."""
    if hasattr(problem, "configure_run"):      # per-run device set-up (indenter path)
        problem.configure_run(run)
    traj = integrate(problem, run.history, control=control, rtol=rtol, progress=progress)
    stats = dict(traj.stats, fluid_load_support_peak=_fls_at_peak(traj))
    return RunResult(run=run.name, time=traj.time, displacement=traj.delta, force=traj.force,
                     stats=stats)


def _fls_at_peak(traj) -> float:
    i = int(abs(traj.force).argmax())
    return float(traj.fluid_force[i] / traj.force[i]) if traj.force[i] else 0.0


def simulate_experiment(experiment, model_spec, *, maxh=None, order: int = 2, rtol: float = 1e-3,
                        progress: bool = True, jit: bool = False) -> list[RunResult]:
    """Simulate every run of ``experiment`` with the model (a ModelSpec or a Biphasic)."""
    model = as_model(model_spec)
    problem = build_problem(experiment.specimen, experiment.test, model,
                            MeshOptions(maxh=maxh, order=order), jit=jit, runs=experiment.runs)
    results = []
    for run in experiment.runs:
        bar = _progress_bar(run, progress)
        t0 = time.perf_counter()
        res = simulate_run(problem, run, experiment.test.control, rtol=rtol,
                           progress=bar.update if bar else None)
        if bar:
            bar.close(time.perf_counter() - t0, res.stats)
        results.append(res)
    return results


class _progress_bar:
    """Simulated-time progress on stderr (tqdm), with steps and an ETA."""

    def __new__(cls, run, enabled):
        if not enabled:
            return None
        return super().__new__(cls)

    def __init__(self, run, enabled):
        from tqdm import tqdm
        self.bar = tqdm(total=float(run.history.t_end), unit="s(sim)", desc=run.name,
                        leave=False, bar_format="{desc}: {percentage:3.0f}% |{bar}| "
                        "t={n:.3g}/{total:.3g} s [{elapsed}<{remaining}] {postfix}")
        self.last = 0.0

    def update(self, t, t_end, steps):
        self.bar.update(t - self.last)
        self.last = t
        self.bar.set_postfix_str(f"steps={steps}", refresh=False)

    def close(self, wall, stats):
        self.bar.close()
