"""The disk cache of verified certificates: key, round trip, atomic write, re-verification, tampering, bypass."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import shiftsynth
from shiftsynth.core.spec import Diffusion, Inputs, LinearDrift, System
from shiftsynth.dynamics.jacobians import DriftMatrix
from shiftsynth.pipeline.cache import CertificateCache, cache_dir, cached_certificate, certificate_key
from shiftsynth.theory.certificate import find_certificate_auto


def chain(n):
    return 0.22244 * np.eye(n) + 0.77756 * np.eye(n, k=-1)


def setup(tmp_path, n=6):
    A = chain(n)
    system = System("c", "discrete", "h", n, LinearDrift(A, np.eye(n)[:, :1], np.zeros(n)), Diffusion("none"))
    inputs = Inputs(("a",), np.zeros((1, 1)))
    cert = find_certificate_auto(system, inputs, 0.1)
    mats = [DriftMatrix("A", A)]
    return system, mats, cert, certificate_key(mats, system, 0.1), CertificateCache(tmp_path)


def rewrite(path, P=None, meta_update=None):
    with np.load(path) as z:
        P0, meta = z["P"], json.loads(bytes(z["meta"]).decode())
    meta.update(meta_update or {})
    buf = io.BytesIO()
    np.savez(buf, P=P0 if P is None else P, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    path.write_bytes(buf.getvalue())


def test_round_trip_reverifies(tmp_path):
    system, mats, cert, key, cache = setup(tmp_path)
    path = cache.store(key, cert)
    assert path.is_file() and not list(tmp_path.glob(".tmp-*"))
    hit = cache.load(key, mats, system, 0.1)
    assert hit is not None and np.array_equal(hit.P, cert.P)
    assert hit.kappa_max == pytest.approx(cert.kappa_max, rel=1e-12)
    assert "re-verified" in hit.notes[-1]


def test_key_depends_on_everything():
    n = 4
    A = chain(n)
    s = System("c", "discrete", "h", n, LinearDrift(A, np.eye(n)[:, :1], np.zeros(n)), Diffusion("none"))
    k0 = certificate_key([DriftMatrix("A", A)], s, 0.1)
    assert certificate_key([DriftMatrix("A", A.copy())], s, 0.1) == k0
    B = A.copy()
    B[1, 0] = np.nextafter(B[1, 0], 1)
    assert certificate_key([DriftMatrix("A", B)], s, 0.1) != k0
    assert certificate_key([DriftMatrix("A", A)], s, 0.1000001) != k0
    assert certificate_key([DriftMatrix("A", A)], System("c", "continuous", "h", n, s.drift, s.diffusion), 0.1) != k0
    assert certificate_key([DriftMatrix("A", A, 0.1)], s, 0.1) != k0
    assert certificate_key([DriftMatrix("A", A)], s, 0.1, kappa=3.0) != k0
    assert certificate_key([DriftMatrix("A", A)], s.with_diffusion(Diffusion("multiplicative", G=0.1 * np.eye(n)[None])), 0.1) != k0
    assert certificate_key([DriftMatrix("A", A), DriftMatrix("A", A)], s, 0.1) != k0


def test_tampered_P_is_rejected_and_removed(tmp_path):
    system, mats, cert, key, cache = setup(tmp_path)
    path = cache.store(key, cert)
    bad = np.array(cert.P)
    bad[0, 0] *= 1e-3  # no longer contracts A (or not positive definite)
    rewrite(path, bad)
    assert cache.load(key, mats, system, 0.1) is None
    assert cache.last_rejection and not path.exists()
    path = cache.store(key, cert)
    rewrite(path, np.eye(6))  # verifies, but a lower rate than stored: altered
    assert cache.load(key, mats, system, 0.1) is None and "stored" in cache.last_rejection


def test_corrupt_and_mismatched_entries_rejected(tmp_path):
    system, mats, cert, key, cache = setup(tmp_path)
    path = cache.store(key, cert)
    path.write_bytes(b"not an npz")
    assert cache.load(key, mats, system, 0.1) is None and "unreadable" in cache.last_rejection
    path = cache.store(key, cert)
    rewrite(path, meta_update={"key": "0" * 64})
    assert cache.load(key, mats, system, 0.1) is None and "mismatch" in cache.last_rejection
    cache.store(key, cert)
    assert cache.load(key, [DriftMatrix("A", chain(7))], system, 0.1) is None and "shape" in cache.last_rejection


def test_cached_helper_computes_once(tmp_path):
    system, mats, cert, _, cache = setup(tmp_path)
    calls = []

    def compute():
        calls.append(1)
        return cert

    c1 = cached_certificate(compute, mats, system, 0.1, kappa=None, cache=cache)
    c2 = cached_certificate(compute, mats, system, 0.1, kappa=None, cache=cache)
    assert calls == [1] and c2.kappa_max == pytest.approx(c1.kappa_max)
    assert cache.clear() == 1


def test_certify_uses_and_bypasses_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SHIFTSYNTH_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("SHIFTSYNTH_NO_CACHE", raising=False)
    assert cache_dir() == tmp_path / "c"
    a = shiftsynth.certify("examples/traffic_discrete.toml", N=4)
    assert len(list((tmp_path / "c").glob("*.npz"))) == 1
    b = shiftsynth.certify("examples/traffic_discrete.toml", N=4)
    assert "loaded from the certificate cache and re-verified" in b.certificate.notes
    assert np.array_equal(a.certificate.P, b.certificate.P)
    c = shiftsynth.certify("examples/traffic_discrete.toml", N=4, cache=False)
    assert "loaded from the certificate cache and re-verified" not in c.certificate.notes
    monkeypatch.setenv("SHIFTSYNTH_NO_CACHE", "1")
    d = shiftsynth.certify("examples/traffic_discrete.toml", N=4)
    assert "loaded from the certificate cache and re-verified" not in d.certificate.notes


@pytest.mark.parametrize("stem", ["nonlinear", "rooms"])
def test_a_cached_certificate_certifies_what_a_fresh_search_does(stem, tmp_path, monkeypatch):
    """Re-verification on load may move kappa_max by a rounding step; no certified number may move with it.

    (It once did: kappa just below the re-verified kappa_max switched the slack rate of Lemma 3 from
    kappa_max / 2 to kappa, and the nonlinear example's eps from 0.2412 to 0.2248.)
    """
    monkeypatch.setenv("SHIFTSYNTH_CACHE_DIR", str(tmp_path))
    spec = f"examples/{stem}.toml"
    fresh = shiftsynth.certify(spec, cache=False).analysis
    shiftsynth.certify(spec, outputs="probabilistic", delta=0.15, N=2)  # another command stores the entry
    warm = shiftsynth.certify(spec).analysis
    assert any(tmp_path.iterdir())
    for name, res in fresh.theorems.items():
        a, b = res.sound.epsilon, warm.theorems[name].sound.epsilon
        assert (a is None and b is None) or a == pytest.approx(b, rel=1e-9), name
