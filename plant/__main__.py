"""Plant demo: ``python -m plant`` prints the upright linearisation and an energy check (§2, §4)."""

from __future__ import annotations

import numpy as np

from plant import RobotParams, Simulator, energy, linearize_upright


def main() -> None:
    """Print the open-loop pitch poles and the energy drift of a free 2 s run."""
    params = RobotParams()
    for mass in (4.5, 6.0, 12.0):
        lin = linearize_upright(mass, params)
        print(f"M = {mass:5.2f} kg: a1 = {lin.a1:+.3f}, a2 = {lin.a2:+.3f}, "
              f"poles = {np.round(np.sort(lin.poles().real), 3)}")
    sim = Simulator(params, x0=[0.0, 0.4, 0.0, 0.5, -1.0, 1.5])
    sim.reset()
    e0 = energy(sim.state[:3], sim.state[3:], 6.0, params)
    for _ in range(2000):
        sim.step([0.0, 0.0])
    e1 = energy(sim.state[:3], sim.state[3:], 6.0, params)
    print(f"free motion over 2 s at dt = 1 ms: relative energy drift {abs(e1 - e0) / abs(e0):.2e}")


if __name__ == "__main__":
    main()
