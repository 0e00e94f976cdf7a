"""Every documented error raises its documented exception, with the CLI's message."""

import numpy as np
import pytest

import pdesync


def test_input_errors_are_value_errors_with_the_cli_message():
    assert issubclass(pdesync.InputError, ValueError)
    g = np.full((2, 5), 0.5)
    cases = [
        (lambda: pdesync.simulate_batch(g, precision="f16"), "precision"),
        (lambda: pdesync.simulate_batch(g, backend="tpu"), "backend"),
        (lambda: pdesync.simulate_batch(np.full((2, 5), 1.5)), "instance 0"),
        (lambda: pdesync.simulate_batch(g, agents=4), "agents"),
        (lambda: pdesync.simulate_batch(g, D1=[1.0, 2.0, 3.0]), "shape"),
        (lambda: pdesync.simulate_batch(g, phases={"x": 1.0}), "unknown"),
        (lambda: pdesync.simulate_batch(g, dt=-1.0), "dt"),
        (lambda: pdesync.simulate_batch(g, t_end=1.0, t_settle=2.0), "t-settle"),
        (lambda: pdesync.simulate_batch(g, threads=0), "threads"),
        (lambda: pdesync.simulate_batch(g, precision="f64", backend="gpu"), "f32"),
        (lambda: pdesync.run(grid=0), "grid"),
        (lambda: pdesync.run(sample_every=0.0), "sample-every"),
        (lambda: pdesync.run(scenario="nope"), "nope"),
        (lambda: pdesync.run(check_from_step=0), "check-from-step"),
        (lambda: pdesync.constants([0.5, 2.0]), "gain"),
        (lambda: pdesync.gains(gains=[0.5, 0.5], grid=1), "grid"),
        (lambda: pdesync.Sweep({"instances": 3}), "needs a run directory"),
        (lambda: pdesync.Sweep({"instances": 3, "grid": -4}, out="x"), "grid"),
        (lambda: pdesync.Sweep({"instances": 3, "nonsense": 1}, out="x"), "nonsense"),
    ]
    for call, part in cases:
        with pytest.raises(pdesync.InputError) as e:
            call()
        assert part in str(e.value), (part, str(e.value))
        assert "\n" not in str(e.value)


def test_input_errors_name_the_parameter_in_their_key():
    g = np.full((2, 5), 0.5)
    for call, key in [
        (lambda: pdesync.simulate_batch(g, dt=-1.0), "dt"),
        (lambda: pdesync.simulate_batch(np.full((2, 5), 1.5)), "gains"),
        (lambda: pdesync.run(grid=0), "grid"),
        (lambda: pdesync.constants([0.5, 2.0]), "gains"),
    ]:
        with pytest.raises(pdesync.InputError) as e:
            call()
        assert e.value.key == key, (key, str(e.value))
    # a message about no single value has no key
    with pytest.raises(pdesync.InputError) as e:
        pdesync.Sweep({"instances": 3})
    assert e.value.key is None


def test_missing_files_raise_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        pdesync.Sweep(tmp_path / "missing.toml")
    s = pdesync.Sweep({"instances": 3, "grid": 10, "t_end": 0.01}, out=tmp_path / "fresh")
    with pytest.raises(FileNotFoundError):
        s.table_dict()
    with pytest.raises(FileNotFoundError):
        s.summary()


def test_a_state_that_stops_being_finite_raises_floating_point_error():
    with pytest.raises(FloatingPointError, match="non-finite"):
        pdesync.run(A=1e308, t_end=0.01, grid=10, backend="cpu")
