"""Issue 14, points 3, 4 (config values), 5 (Dask) and 7: checked resumes and run-study's inputs.

Each CLI case asserts exit status 2, one line naming the file (and key), and
that nothing under the test folder changed; resumes must give the bytes of an
uninterrupted run. The trial simulator is test_run_study's seeded stand-in.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from test_faults_outputs import one_line, study_toml, tree
from test_run_study import digest, fake_run_trial, small_config

from cli.run_study import main as study_main
from nirsflow.errors import UserError
from sim.study import load_study, run_study


@pytest.fixture
def fake_runner(monkeypatch):
    import sim.study

    monkeypatch.setattr(sim.study, "_default_runner", lambda: fake_run_trial)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished 2-participant study (the uninterrupted reference)."""
    out = tmp_path_factory.mktemp("done") / "study"
    run_study(small_config(participants=2), out, trial_runner=fake_run_trial)
    return out


# --- 3. checked resume ------------------------------------------------------------------

def test_resume_under_another_config_is_refused_naming_the_keys(finished, tmp_path, capsys,
                                                                 fake_runner):
    out = tmp_path / "study"
    shutil.copytree(finished, out)
    toml = tmp_path / "s.toml"
    toml.write_text('[study]\nname = "test"\nseed = 6\nparticipants = 2\n'
                    "[protocol]\nbaseline_s = 5.0\nrest_s = 10.0\nend_rest_s = 10.0\n"
                    '[trial]\nfacility = "small"\ntimeout_s = 300.0\n')
    before = tree(tmp_path)
    assert study_main([str(toml), "--out", str(out), "-q"]) == 2
    one_line(capsys, out, "study.seed", "trial.timeout_s", "another configuration")
    assert tree(tmp_path) == before


def test_fewer_participants_never_remove_anyone(finished, tmp_path):
    out = tmp_path / "study"
    shutil.copytree(finished, out)
    run_study(small_config(participants=2), out, participants=1, trial_runner=fake_run_trial)
    assert digest(out) == digest(finished)
    assert list(pd.read_csv(out / "participants.tsv", sep="\t")["participant_id"]) == [
        "sub-01", "sub-02"]


def test_partial_then_full_run_equals_an_uninterrupted_one(finished, tmp_path):
    out = tmp_path / "study"
    run_study(small_config(participants=2), out, participants=1, trial_runner=fake_run_trial)
    assert not (out / "sub-02").exists()
    run_study(small_config(participants=2), out, trial_runner=fake_run_trial)
    assert digest(out) == digest(finished)


def test_raising_the_participant_count_extends_the_study(finished, tmp_path):
    out = tmp_path / "study"
    shutil.copytree(finished, out)
    run_study(small_config(participants=3), out, participants=3, trial_runner=fake_run_trial)
    assert (out / "sub-03").is_dir()
    keep = {k: v for k, v in digest(finished).items() if k.startswith("sub-0")}
    assert {k: v for k, v in digest(out).items() if k in keep} == keep


# --- 4. config values, before anything is written ---------------------------------------

@pytest.mark.parametrize("extra, key", [
    ({"delays_s": "[0.0, -0.5]"}, "study.delays_s"),
    ({"delays_s": "[0.0, nan]"}, "study.delays_s"),
    ({"modalities": "[]"}, "study.modalities"),
    ({"modalities": '["telepathic"]'}, "study.modalities"),
])
def test_bad_design_values_are_one_line_before_anything_is_written(tmp_path, capsys, extra, key):
    toml = study_toml(tmp_path / "s.toml", **extra)
    before = tree(tmp_path)
    assert study_main([str(toml), "--out", str(tmp_path / "o"), "-q"]) == 2
    one_line(capsys, toml, key)
    assert tree(tmp_path) == before and not (tmp_path / "o").exists()


@pytest.mark.parametrize("trial, key", [
    ('facility = "atlantis"', "trial.facility"),
    ('facility = "missing.toml"', "trial.facility"),
    ("timeout_s = 1e6", "trial.timeout_s"),
    ("physics_hz = 3600000", "trial.physics_hz"),
])
def test_bad_trial_values_are_one_line_before_anything_is_written(tmp_path, capsys, trial, key):
    toml = tmp_path / "s.toml"
    toml.write_text(f'[study]\nname = "t"\nparticipants = 1\n[trial]\n{trial}\n')
    assert study_main([str(toml), "--out", str(tmp_path / "o"), "-q"]) == 2
    one_line(capsys, toml, key)
    assert not (tmp_path / "o").exists()


def test_protocol_times_are_bounded(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text("[protocol]\nrest_s = 1e9\n")
    with pytest.raises(UserError, match="protocol.rest_s"):
        load_study(toml)


# --- 5 and 7. Dask addresses ------------------------------------------------------------

@pytest.mark.parametrize("address, words", [
    ("tcp//127.0.0.1:8786", "malformed"),
    ("tcp://127.0.0.1:99999", "malformed"),
    ("tls://127.0.0.1:8786", "needs certificates"),
    ("tcp://127.0.0.1:9", "cannot reach the Dask scheduler"),  # discard port: nobody listens
])
def test_bad_dask_addresses_are_one_line_before_anything_is_written(tmp_path, capsys, address,
                                                                     words, monkeypatch):
    import sim.study

    toml = study_toml(tmp_path / "s.toml")
    out = tmp_path / "o"
    orig = sim.study._dask_client
    monkeypatch.setattr(sim.study, "_dask_client", lambda a, s, t: orig(a, s, 2.0))
    assert study_main([str(toml), "--out", str(out), "--dask", address, "-q"]) == 2
    one_line(capsys, address, words)
    assert not out.exists()


def _openssl_certs(folder: Path) -> dict[str, Path]:
    """A self-signed CA and one certificate it signs, for 127.0.0.1 (via the openssl CLI)."""
    ca_key, ca, key, csr, cert = (folder / n for n in ("ca.key", "ca.pem", "node.key",
                                                        "node.csr", "node.pem"))
    ext = folder / "ext.cnf"
    ext.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run = lambda *a: subprocess.run(["openssl", *a], check=True, capture_output=True)  # noqa: E731
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(ca_key), "-out", str(ca),
        "-days", "2", "-subj", "/CN=nirsflow-test-ca")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(csr),
        "-subj", "/CN=localhost")
    run("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key),
        "-CAcreateserial", "-out", str(cert), "-days", "2", "-extfile", str(ext))
    return {"ca": ca, "cert": cert, "key": key}


def test_tls_scheduler_with_certificates_gives_the_same_bytes(finished, tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl CLI not installed (needed to make test certificates)")
    from distributed import LocalCluster
    from distributed.security import Security

    certs = _openssl_certs(tmp_path)
    sec = Security(tls_ca_file=str(certs["ca"]), tls_scheduler_cert=str(certs["cert"]),
                   tls_scheduler_key=str(certs["key"]), tls_worker_cert=str(certs["cert"]),
                   tls_worker_key=str(certs["key"]), tls_client_cert=str(certs["cert"]),
                   tls_client_key=str(certs["key"]), require_encryption=True)
    out = tmp_path / "study"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tls",
                      host="127.0.0.1", security=sec, dashboard_address=":0") as cluster:
        assert cluster.scheduler_address.startswith("tls://")
        run_study(small_config(participants=2), out, dask_address=cluster.scheduler_address,
                  dask_security={k: str(v) for k, v in certs.items()},
                  trial_runner=fake_run_trial)
    assert digest(out) == digest(finished)
