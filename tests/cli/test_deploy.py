"""deploy/: the systemd unit is sandboxed and the MAVLink router is private (issue 13)."""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
UNIT = DEPLOY / "panelsweep.service"
ROUTER = DEPLOY / "mavlink-router.conf"
MAX_EXPOSURE = 4.0


def _ini(path: Path) -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> every value (systemd and mavlink-router repeat keys; '\\' continues a
    line; '#' starts a comment line)."""
    out: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    section, pending = "", ""
    for raw in path.read_text().splitlines():
        line = pending + raw.strip()
        pending = ""
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        out[section][key.strip()].append(value.strip())
    return out


def test_unit_has_the_hardening_directives():
    svc = _ini(UNIT)["Service"]
    one = {k: v[-1] for k, v in svc.items()}
    assert one["User"] == "panelsweep" and one["NoNewPrivileges"] == "yes"
    assert one["ProtectSystem"] == "strict" and one["StateDirectory"] == "panelsweep"
    assert one["ProtectHome"] == "yes" and one["PrivateTmp"] == "yes"
    assert one["CapabilityBoundingSet"] == "" and one["AmbientCapabilities"] == ""
    assert one["UMask"] == "0077"
    assert one["DevicePolicy"] == "closed"
    allowed = " ".join(svc["DeviceAllow"])
    for dev in ("gpiochip", "gpiomem", "i2c", "ttyAMA"):
        assert dev in allowed, dev
    assert set(one["RestrictAddressFamilies"].split()) == {"AF_INET", "AF_INET6", "AF_UNIX"}
    assert one["IPAddressDeny"] == "any" and one["IPAddressAllow"] == "localhost"
    assert svc["SystemCallFilter"][0] == "@system-service"
    assert svc["SystemCallFilter"][1].startswith("~@privileged")
    for k in ("ProtectKernelTunables", "ProtectKernelModules", "ProtectControlGroups",
              "RestrictNamespaces", "RestrictSUIDSGID", "LockPersonality"):
        assert one[k] == "yes", k
    # everything the service writes is inside its state directory (ProtectSystem=strict): the
    # journal in $XDG_STATE_HOME/panelsweep, the flight directories under its working directory
    # (flights/), both found again on a restart (resume by default: companion/flightdir.py)
    exec_start = one["ExecStart"]
    assert "--journal" not in exec_start and "--flight-dir" not in exec_start, exec_start
    assert one["WorkingDirectory"] == "/var/lib/panelsweep"
    env = " ".join(svc["Environment"])
    assert "XDG_STATE_HOME=/var/lib/panelsweep" in env.split(), env
    assert "127.0.0.1" in exec_start


def test_signing_is_a_setting_of_the_config_file_the_unit_reads(tmp_path, monkeypatch, capsys):
    from companion.cli import main
    from companion.cli._args import SIGNING_KEY_ENV

    svc = _ini(UNIT)["Service"]
    assert svc["EnvironmentFile"] == ["-/etc/panelsweep/panelsweep.conf"]
    conf = {}
    for line in (DEPLOY / "panelsweep.conf").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            k, _, v = line.partition("=")
            conf[k] = v
    assert conf == {SIGNING_KEY_ENV: ""}        # shipped off; the guide says how to turn it on
    assert f"{SIGNING_KEY_ENV}=/etc/panelsweep/keys/" in (DEPLOY / "panelsweep.conf").read_text()
    # the setting is --signing-key's: a key others may read is refused the same way (exit 2,
    # one line, before anything connects), for fly and sim alike
    key = tmp_path / "k.key"
    key.write_text("ab" * 32)
    key.chmod(0o644)
    monkeypatch.setenv(SIGNING_KEY_ENV, str(key))
    for argv in (["fly", "--sim", "no-such-mission.yaml"], ["sim", "--listen",
                                                            "udpin:127.0.0.1:0"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(key) in err[0] and "chmod 600" in err[0], err
        assert "ab" * 32 not in err[0]
    # empty means off (the shipped file): fly goes on to the mission, which is what fails here
    monkeypatch.setenv(SIGNING_KEY_ENV, "")
    assert main(["fly", "--sim", str(tmp_path / "no-such-mission.yaml")]) == 2
    assert "no-such-mission.yaml" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_security_exposure_at_most_4():
    res = subprocess.run(["systemd-analyze", "security", "--offline=yes", str(UNIT)],
                         capture_output=True, text=True, timeout=60)
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", res.stdout + res.stderr)
    assert m, res.stdout[-1000:] + res.stderr[-1000:]
    assert float(m.group(1)) <= MAX_EXPOSURE, res.stdout


def test_mavlink_router_is_private_by_default():
    conf = _ini(ROUTER)
    assert conf["General"]["TcpServerPort"] == ["0"]          # no TCP server
    udp = {s: v for s, v in conf.items() if s.startswith("UdpEndpoint")}
    assert udp
    for name, ep in udp.items():
        assert ep["Mode"] == ["Normal"], name                  # sends to a named address
        assert ep["Address"][0] not in ("0.0.0.0", "::", ""), name
    assert udp["UdpEndpoint companion"]["Address"] == ["127.0.0.1"]
    assert not any(s.startswith("TcpEndpoint") for s in conf)


def test_operator_guide_says_what_exposing_the_router_means():
    text = (DEPLOY / "OPERATOR.md").read_text()
    assert "Exposing the MAVLink router" in text
    sec = text[text.index("Exposing the MAVLink router"):]
    assert "0.0.0.0" in sec and "sign" in sec.lower()
