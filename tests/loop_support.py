"""Shared inputs of the loop's command-line tests (test_loop_cli, test_batch)."""


def plug_program(fast: float, slow: float, hold: float) -> str:
    """Experiment TOML of a 1 mm x 3 mm confined plug: ramps to 0.05 mm over ``fast`` and
    ``slow`` seconds, each held ``hold`` seconds."""
    return f"""
name = "plug"
[specimen]
geometry = "axisymmetric"
thickness = "1 mm"
width = "3 mm"
[test]
kind = "confined-compression"
control = "displacement"
[[runs]]
name = "fast"
program = [{{ ramp = "0.05 mm", over = "{fast:g} s" }}, {{ hold = "{hold:g} s" }}]
[[runs]]
name = "slow"
program = [{{ ramp = "0.05 mm", over = "{slow:g} s" }}, {{ hold = "{hold:g} s" }}]
"""
