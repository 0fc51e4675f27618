"""The BLAS single-thread context of the MPCs (uwsim.controllers.mpc_common._OneBlasThread)."""

from uwsim.controllers.mpc_common import _OneBlasThread


class FakeBlas:
    """A threadpoolctl library controller stand-in that records the thread counts set."""

    def __init__(self, threads):
        self.threads, self.calls = threads, []

    def get_num_threads(self):
        self.calls.append("get")
        return self.threads

    def set_num_threads(self, n):
        self.calls.append(n)
        self.threads = n


def test_one_thread_inside_restored_after_and_inner_levels_touch_nothing():
    libs = [FakeBlas(4), FakeBlas(2)]
    ctx = _OneBlasThread(libs)
    with ctx:
        assert [lib.threads for lib in libs] == [1, 1]
        calls = [list(lib.calls) for lib in libs]
        with ctx:
            with ctx:
                assert [lib.threads for lib in libs] == [1, 1]
        assert [lib.calls for lib in libs] == calls  # the inner levels neither query nor set
        assert [lib.threads for lib in libs] == [1, 1]
    assert [lib.threads for lib in libs] == [4, 2]
    with ctx:  # usable again after the outermost exit
        assert [lib.threads for lib in libs] == [1, 1]
    assert [lib.threads for lib in libs] == [4, 2]
