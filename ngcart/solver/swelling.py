"""Free-swelling pre-step: the state of a specimen in its bath before the test program.

A model with a swelling effect (``Effect.swells``, e.g. ``osmotic``) is not in equilibrium at the
mesh's reference state (J = 1 carries the swelling pressure pi(1)).  Before every run the
device is let swell in the run's bath at zero platen force (force control, p = 0 on the
drained surfaces) until equilibrium; the test program then starts from that state: its time,
platen displacement and force are counted from the end of the pre-step (zero force, the
swollen platen position), the solid keeps its swelling pre-stress and pre-stretch (fibres
included).  Under the device's own constraints: an unconfined plug swells freely (isotropically
for a homogeneous specimen), a confined column swells axially in its chamber.

Duration: ``SWELL_TIMES`` consolidation times L^2/(H_A k0) (L the largest extent of the mesh,
H_A the aggregate modulus of the base solid: the swelling pressure only stiffens the response,
so this is an upper bound on the relaxation time); the slowest mode has then decayed by
exp(-pi^2/4 SWELL_TIMES) < 1e-20.  Steps: a fixed geometric grid (``STEPS`` steps from 1e-4 of the
duration), so that the pre-step of a perturbed model (finite-difference sensitivities) takes the
same steps.

Source: the free-swelling hydration step of ucompress (Hennessy et al.); FEBio's biphasic
pre-swelling analyses (Ateshian et al. 2004, J Biomech Eng 126:537).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: duration of the pre-step in consolidation times L^2/(H_A k0)
SWELL_TIMES = 20.0
#: steps of the pre-step's geometric time grid
STEPS = 40


@dataclass(frozen=True)
class Swelling:
    """The pre-step's curve: time (s), platen displacement (mm, positive in compression: the
    swollen specimen pushes the platen up, so it is negative), platen force (N or N/mm, ~0);
    ``stretch``: final axial stretch 1 - delta/thickness; ``rate``: |d delta/dt| over the last
    step relative to |delta| per duration (an equilibrium check, ~0)."""

    time: np.ndarray
    displacement: np.ndarray
    force: np.ndarray
    stretch: float
    rate: float

    def to_dict(self) -> dict:
        return {"time": self.time, "displacement": self.displacement, "force": self.force,
                "stretch": self.stretch, "rate": self.rate}


def duration(problem) -> float:
    """SWELL_TIMES consolidation times of the problem's largest extent (s)."""
    from ..model import lame
    pts = np.array([v.point for v in problem.mesh.vertices])
    L = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
    v = problem.model.values
    mu, lam = lame(v["E"], v["nu"])
    return SWELL_TIMES * L * L / ((lam + 2 * mu) * v["k0"])


def time_grid(t_end: float, steps: int = STEPS) -> np.ndarray:
    """0 and ``steps`` geometric times from 1e-4 t_end to t_end."""
    return np.concatenate([[0.0], np.geomspace(1e-4 * t_end, t_end, steps)])


def free_swelling(problem, *, t_end: float | None = None, steps: int = STEPS) -> Swelling:
    """Let ``problem`` swell at zero platen force from its reference state; afterwards its
    ``reset()`` restores the swollen state (``problem.set_initial_state``).  Returns the curve."""
    from ..protocol import from_program
    from .stepper import integrate
    problem.set_initial_state(None)
    t_end = t_end or duration(problem)
    history = from_program([{"hold": f"{t_end!r} s"}], "force")
    E, h = problem.model.values["E"], problem.thickness
    u_ref = 0.1 * h
    p_ref = E * u_ref / h
    scales = {"obs": u_ref, "p": p_ref, "blocks": {"u": u_ref, "p": p_ref, "l": p_ref, "d": u_ref}}
    traj = integrate(problem, history, control="force", times=time_grid(t_end, steps), scales=scales)
    d = np.asarray(traj.delta, float)
    problem.set_initial_state(problem.gf.vec.FV().NumPy().copy(), delta=float(d[-1]))
    dt = traj.time[-1] - traj.time[-2]
    rate = abs(d[-1] - d[-2]) / dt * t_end / max(abs(d[-1]), 1e-300)
    return Swelling(np.asarray(traj.time, float), d, np.asarray(traj.force, float),
                    1.0 - float(d[-1]) / h, float(rate))
