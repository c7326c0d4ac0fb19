"""Discovery's HEARTBEATs go only where something lags, and DCPSTopic stays silent (issue 18).

tests/python/heartbeat_probe.py starts a realtime paper run (five DDS participants) in a private
network namespace, announces a participant whose discovery readers never acknowledge anything,
and counts on loopback, for three seconds, the HEARTBEATs of the nodes' built-in discovery
writers by destination. Upstream RustDDS 0.15.1 sends each of them to every matched reader while
one lags, and heartbeats from writers that never wrote a sample and from DCPSTopic (one sample
per endpoint created): at 64 participants that storm was most of the start-up traffic
(docs/upstream/rustdds-heartbeat-to-all.md, rustdds-dcpstopic.md). The vendored patches
(vendor/rustdds, `formation patch`) remove each; each assertion below fails without its patch.
Measured: with every patch, 150 from each SEDP writer to the mute participant, none from the
participant-message and DCPSTopic writers, none to the others; with the HEARTBEAT targeting
removed (the other two not yet written), 600 to the mute participant and 3000 to the others;
with the never-written and DCPSTopic patches removed, 150 from each of the four writers.
The same window counts each participant's SPDP announcements: a new participant (the mute one)
makes each announce itself every second for 3 s (rustdds-spdp-startup.md): 2 each in the
window with the patch, 0 without.

Needs root, `unshare`, `ip` and the release binaries; skipped with the reason where any is
missing, except under CI=true, where it fails.
"""

from pathlib import Path

from guards import run_missing, run_probe, skip_or_fail

REPO = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).resolve().parent / "heartbeat_probe.py"
# The built-in writers' entity ids, as heartbeat_probe.py keys them.
PUBLICATIONS, SUBSCRIPTIONS, TOPICS, PARTICIPANT_MESSAGE = (
    "000003c2", "000004c2", "000002c2", "000200c2")

skip_or_fail(run_missing(REPO, ("formation", "world_node", "agent_node"), ("yaml",)),
             "heartbeat targeting test")

import yaml  # noqa: E402  (after the check above)


def test_periodic_heartbeats_go_only_to_the_reader_that_lags(tmp_path):
    doc = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())
    doc["simulation"]["t_final"] = 9.0  # start-up, one second, three seconds of capture
    scenario = tmp_path / "paper9.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    r, detail = run_probe(PROBE, REPO, tmp_path / "run", tmp_path / "probe.json",
                          ["--scenario", str(scenario)])
    mute = r["to_mute"]
    sedp = mute[PUBLICATIONS] + mute[SUBSCRIPTIONS]
    print(f"HEARTBEATs of the discovery writers in 3 s: to the lagging participant {mute}, "
          f"to the others {r['to_others']}")
    # Five participants, two SEDP writers each with announcements, every 100 ms while the
    # reader lags.
    assert sedp >= 100, f"the lagging participant got {sedp} SEDP HEARTBEATs{detail}"
    # A participant that is up to date may get one now and then (an endpoint announced in the
    # window); a copy of every one is the upstream behaviour.
    assert r["to_others"] <= sedp // 10, (
        f"{r['to_others']} HEARTBEATs went to participants that lag in nothing ({sedp} to the "
        f"one that does): every reader gets them{detail}")
    # Never written: nothing to lag behind in (upstream: 10 a second each).
    assert mute[PARTICIPANT_MESSAGE] == 0, (
        f"{mute[PARTICIPANT_MESSAGE]} HEARTBEATs of a participant-message writer that never "
        f"wrote a sample{detail}")
    # Nothing is written on DCPSTopic, so its writer heartbeats nobody (upstream: one sample
    # per endpoint, and the HEARTBEATs for them).
    assert mute[TOPICS] == 0, f"{mute[TOPICS]} HEARTBEATs of the DCPSTopic writer{detail}"
    # A new participant (the mute one) came 1.3 s before the window: every participant of the
    # run announces itself every second until 3 s after it (upstream: every 10 s, so at most
    # one announcement each in 3 s).
    spdp = r["spdp"]
    print(f"SPDP announcements in 3 s, by participant: {sorted(spdp.values())}")
    assert len(spdp) == 5 and min(spdp.values()) >= 2, (
        f"SPDP announcements in 3 s {spdp}: not every participant of the run announced itself "
        f"at least twice while a new one appeared{detail}")
