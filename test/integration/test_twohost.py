"""Plant and controller on two "hosts": network namespaces joined by a veth (make twohost).

scripts/twohost.sh sets the namespaces up, runs the plant in one and the controller in the other
(DDS discovery over the veth only: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, static peer, UDPv4),
closes the loop at 2 kHz realtime, and tears everything down. Run with 0, 1 and 5 ms added to
every command by the fault injector (the kernel has no netem). Figures are printed; the bounds
are loose (a shared host): the loop ran over the link, at about its rate, and the added delay
shows in the measured round trip. Skipped with the reason where namespaces are not permitted.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / 'scripts' / 'twohost.sh'
DURATION_S = float(os.environ.get('DZ_TWOHOST_S', '5'))


def _namespaces_permitted() -> str | None:
    """None when this process may create network namespaces, else the reason it may not."""
    if shutil.which('ip') is None:
        return 'iproute2 (ip) is not installed'
    probe = f'dzprobe{os.getpid() % 100000}'
    proc = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if proc.returncode != 0:
        return f'cannot create a network namespace: {proc.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return None


@pytest.fixture(scope='module')
def permitted() -> None:
    reason = _namespaces_permitted()
    if reason:
        pytest.skip(reason)


@pytest.mark.twohost
@pytest.mark.timeout(300)
@pytest.mark.parametrize('delay_ms', [0.0, 1.0, 5.0])
def test_loop_over_a_veth_between_two_namespaces(permitted, tmp_path, delay_ms, capsys):
    name = f'dz{os.getpid() % 100000}'
    out = tmp_path / 'figures.json'
    env = dict(os.environ)  # the session's ROS_DOMAIN_ID; discovery is set by the script
    try:
        proc = subprocess.run([str(SCRIPT), 'run', name, str(delay_ms), str(DURATION_S),
                               str(out)], capture_output=True, text=True, timeout=240, env=env)
    finally:
        subprocess.run([str(SCRIPT), 'down', name], capture_output=True, timeout=30)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert f'{name}-a' not in listed and f'{name}-b' not in listed, 'not torn down'
    fig = json.loads(out.read_text())
    with capsys.disabled():
        print(f'\ntwo hosts, +{delay_ms:g} ms: {json.dumps(fig)}')
    # The loop closed over the link: the plant ran its samples and the controller answered.
    assert fig['step'] == round(DURATION_S * 2000)
    assert fig['analysis_received'] > 0.5 * fig['step'] and fig['controller_diagnostics_seen']
    assert fig['rejected_commands'] == 0
    # The added delay is in the round trip (loose: the host adds its own).
    assert fig['latency_p50_us'] >= delay_ms * 1e3, fig
