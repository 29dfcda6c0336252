"""`elle bench lanes`' figures from a received state stream (pure)."""

from types import SimpleNamespace

from eval.bench.lanes import STATE_HZ, _figures


def _stream(seqs, sent):
    return SimpleNamespace(states=[(s, 100.0 + s / STATE_HZ) for s in seqs], frames=7, frames_sent=20, sent=sent, t_first=100.0)


def test_a_whole_stream_has_one_period_holes_and_no_loss():
    f = _figures(_stream(range(100), 100))
    assert f["states_lost_pct"] == 0.0 and f["longest_state_hole_ms"] == 20.0 and f["holes_over_bound"] == 0
    assert f["state_latency_p99_ms"] == 0.0 and (f["frames_sent"], f["frames_received"]) == (20, 7)


def test_a_run_of_lost_states_is_a_hole_as_a_staleness_bound_sees_it():
    seqs = [s for s in range(100) if not 20 <= s < 32]  # 12 lost: 13 periods between seq 19 and seq 32
    f = _figures(_stream(seqs, 100))
    assert f["states_lost_pct"] == 12.0
    assert f["longest_state_hole_ms"] == 260.0 and f["holes_over_bound"] == 1


def test_states_lost_at_the_end_count_up_to_the_number_sent():
    f = _figures(_stream(range(80), 100))
    assert f["states_lost_pct"] == 20.0 and f["longest_state_hole_ms"] == 420.0
