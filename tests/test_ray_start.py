"""A local Ray that misses its 30 s start-up window on a busy machine is started again."""

from __future__ import annotations

import pytest

from datagen.run.ray_backend import START_TRIES, init_ray


class FakeRay:
    def __init__(self, failures: int) -> None:
        self.failures, self.inits, self.shutdowns = failures, 0, 0

    def init(self, **kw):
        self.inits += 1
        if self.inits <= self.failures:
            raise Exception("The current node timed out during startup. This could happen "
                            "because some of the raylet failed to startup")

    def shutdown(self):
        self.shutdowns += 1


def test_a_start_up_timeout_is_tried_again():
    ray = FakeRay(failures=START_TRIES - 1)
    init_ray(ray, num_cpus=2)
    assert ray.inits == START_TRIES and ray.shutdowns == START_TRIES - 1


def test_it_gives_up_after_its_tries_and_never_retries_a_cluster_or_other_errors():
    with pytest.raises(Exception, match="timed out during startup"):
        init_ray(FakeRay(failures=START_TRIES), num_cpus=2)
    remote = FakeRay(failures=1)
    with pytest.raises(Exception, match="timed out"):
        init_ray(remote, address="ray://head:10001")
    assert remote.inits == 1

    class Broken(FakeRay):
        def init(self, **kw):
            self.inits += 1
            raise ValueError("bad num_cpus")

    b = Broken(0)
    with pytest.raises(ValueError):
        init_ray(b, num_cpus=-1)
    assert b.inits == 1
