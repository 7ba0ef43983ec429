"""Detector mode in worker processes: each worker steps a chunk of envs and detects them in
one batch; the result is the same as all envs in this process."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor

from rl import EnvConfig
from rl.perception.colour_detector import COLOUR
from rl.vec.chunked_subproc import chunk_sizes
from tests.rl.conftest import vec_env


@pytest.mark.slow
def test_a_failing_worker_raises_its_error_and_close_still_works() -> None:
    venv = vec_env(EnvConfig(), 2, seed=1, vec="pool", detector=COLOUR, n_workers=2, source="detector")
    venv.reset()
    procs = list(venv.processes)
    with pytest.raises(TypeError):
        venv.env_method("step", indices=[1])  # a bad call inside worker 1's env
    procs[0].kill()  # a worker that dies outright
    procs[0].join()
    with pytest.raises(RuntimeError, match="worker"):
        venv.get_attr("render_mode")
    venv.close()  # neither stops the shut-down
    assert all(not p.is_alive() for p in procs)


def test_chunk_sizes_split_contiguously_and_evenly() -> None:
    assert chunk_sizes(5, 2) == [3, 2]
    assert chunk_sizes(2, 8) == [1, 1]
    assert chunk_sizes(16, 2) == [8, 8]
    assert sum(chunk_sizes(7, 3)) == 7


@pytest.mark.slow
def test_workers_match_one_process_step_for_step() -> None:
    cfg = EnvConfig(max_steps=10)  # short episodes: auto-resets happen
    workers = vec_env(cfg, 3, seed=4, vec="pool", detector=COLOUR, n_workers=2, source="detector")
    local = vec_env(cfg, 3, seed=4, vec="dummy", detector=COLOUR, source="detector")
    rng = np.random.default_rng(0)
    try:
        assert workers.num_envs == 3
        np.testing.assert_array_equal(workers.reset(), local.reset())
        dones_seen = 0
        for _ in range(25):
            a = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
            ow, rw, dw, iw = workers.step(a)
            ol, rl_, dl, il = local.step(a)
            np.testing.assert_array_equal(ow, ol)
            np.testing.assert_array_equal(rw, rl_)
            np.testing.assert_array_equal(dw, dl)
            for a_info, b_info in zip(iw, il, strict=True):
                assert a_info["ball_found"] == b_info["ball_found"]
                if "terminal_observation" in b_info:
                    np.testing.assert_array_equal(a_info["terminal_observation"], b_info["terminal_observation"])
            dones_seen += int(dw.sum())
        assert dones_seen >= 3
        # SB3's reseeding at learn(): seeds go to the right env in the right worker
        workers.seed(7)
        local.seed(7)
        np.testing.assert_array_equal(workers.reset(), local.reset())
    finally:
        workers.close()
        local.close()


@pytest.mark.slow
def test_attribute_and_method_calls_reach_the_right_env() -> None:
    venv = vec_env(EnvConfig(), 3, seed=1, vec="pool", detector=COLOUR, n_workers=2, source="detector")
    try:
        assert venv.env_is_wrapped(Monitor) == [True, True, True]
        assert venv.get_attr("render_mode") == [None, None, None]
        for i in range(3):  # envs 0 and 1 live in worker 0, env 2 in worker 1
            venv.set_attr("probe", 10 + i, indices=[i])
        assert venv.get_attr("probe") == [10, 11, 12]
        assert venv.get_attr("probe", indices=[2, 0, 1]) == [12, 10, 11]  # in the order asked
        assert venv.get_attr("probe", indices=-1) == [12]  # negative indices count from the end
        assert venv.env_method("get_wrapper_attr", "probe", indices=[1, 2]) == [11, 12]
        with pytest.raises(AttributeError, match="no_such_attribute"):
            venv.get_attr("no_such_attribute")
        venv.reset()  # the workers survived the error and no stale reply is left in a pipe
        assert venv.get_attr("probe", indices=[0]) == [10]
    finally:
        venv.close()


class _Remote:
    """A worker's end of its pipe whose main process has ended: a kill resets the connection."""

    def __init__(self, fail: type[BaseException], after: int = 0) -> None:
        self.fail, self.after, self.closed, self.sent = fail, after, False, []

    def recv(self):
        if self.after == 0:
            raise self.fail(104, "Connection reset by peer") if issubclass(self.fail, OSError) else self.fail()
        self.after -= 1
        return "get_attr", ("render_mode", None)

    def send(self, reply) -> None:
        raise ConnectionResetError(104, "Connection reset by peer")

    def close(self) -> None:
        self.closed = True


@pytest.mark.parametrize("fail, after", [(ConnectionResetError, 0), (EOFError, 0), (EOFError, 1)])
def test_a_worker_whose_main_process_was_killed_ends_quietly_and_closes_its_envs(fail, after) -> None:
    # a SIGTERM of `rl train` left each worker printing a ConnectionResetError traceback
    from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

    from rl.vec.chunked_subproc import _worker

    closed = []

    class _Envs:
        render_mode = None

        def get_attr(self, name, indices=None):
            return [None]

        def close(self) -> None:
            closed.append(True)

    remote = _Remote(fail, after)
    _worker(remote, _Remote(EOFError), CloudpickleWrapper(_Envs))  # returns, raises nothing
    assert remote.closed and closed == [True]
