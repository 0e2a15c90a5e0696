"""StepSync: the weld supervisor's lockstep step sees the inputs of its stamp only, whatever the order
in which the topics deliver them."""
import pytest

from wmm_control.step_sync import StepSync

NOW, PREV = ('error', 'joints'), ('arm', 'base')
MS = 1_000_000


def _run(arrivals, give_up_s=1.0):
    """Feed (stream, stamp) arrivals; after each, step what may be stepped. -> [(t, seen)]."""
    sync = StepSync(NOW, PREV, give_up_s)
    log, steps = [], []
    for stream, t in arrivals:
        sync.add(stream, t, lambda s=stream, t=t: log.append((s, t)))
        while True:
            k = sync.next_step(0.0)
            if k is None:
                break
            for fn in sync.take(k):
                fn()
            steps.append((k, tuple(log)))
            log.clear()
    return steps, sync


def _random_lockstep_arrivals(rng, n):
    """An arrival order the supervisor can see in a lockstep run of n steps: the sim sends the sensors of
    t_k once it has the controllers' answers to t_{k-1}; those answers reach us on other topics, so
    they may come before or after the sensors of t_k, and the answers to t_k (computed from the sensors
    of t_k) may even overtake the sensors of t_k on their way to us."""
    times = {s: [] for s in NOW + PREV}
    for k in range(n):
        sensors_at = 2 * k + rng.random()          # sensor set t_k leaves the sim in its slot
        for s in NOW:
            times[s].append(sensors_at + rng.random() * 0.1)
        answer_at = 2 * k + rng.random() * 2.5     # anywhere from before our sensors of t_k to after t_{k+1}'s
        for s in PREV:
            times[s].append(answer_at + rng.random() * 0.1)
    # one stream is one reliable writer: its own messages arrive in order
    events = [(at, (s, k * 10 * MS)) for s, ts in times.items() for k, at in enumerate(sorted(ts))]
    return [m for _, m in sorted(events)]


def test_every_arrival_order_gives_the_same_steps_and_inputs():
    import random
    rng = random.Random(7)
    results = {tuple(_run(_random_lockstep_arrivals(rng, 4))[0]) for _ in range(300)}
    assert len(results) == 1
    steps = results.pop()
    assert [k for k, _ in steps] == [0, 10 * MS, 20 * MS, 30 * MS]
    # step t_k saw the sensors of t_k and the commands of t_{k-1}, never those of t_k
    assert steps[1][1] == (('arm', 0), ('base', 0), ('error', 10 * MS), ('joints', 10 * MS))
    assert all(('arm', k) not in seen for k, seen in steps)


def test_a_step_waits_for_the_previous_commands():
    sync = StepSync(NOW, PREV, 1.0)
    for s in NOW:
        sync.add(s, 0, lambda: None)
    assert sync.next_step(0.0) == 0       # t_0 needs no previous commands
    sync.take(0)
    for s in NOW:
        sync.add(s, 10, lambda: None)
    sync.add('arm', 0, lambda: None)
    assert sync.next_step(0.0) is None     # base of t_0 still in flight
    sync.add('base', 0, lambda: None)
    assert sync.next_step(0.0) == 10


def test_a_lost_input_is_given_up_after_give_up_s_of_wall_time():
    sync = StepSync(NOW, PREV, 0.5)
    sync.add('error', 0, lambda: None)
    assert sync.next_step(10.0) is None and sync.next_step(10.4) is None
    assert sync.next_step(10.6) == 0 and sync.gave_up == 1


def test_a_later_sample_means_the_earlier_one_was_lost():
    sync = StepSync(NOW, PREV, 100.0)
    sync.add('error', 0, lambda: None)
    sync.add('joints', 10, lambda: None)    # joints of t_0 lost: its t_1 arrived
    assert sync.next_step(0.0) == 0
    seen = sync.take(0)
    assert len(seen) == 1                   # joints of t_1 waits for step t_1


def test_give_up_must_be_positive():
    with pytest.raises(ValueError):
        StepSync(NOW, PREV, 0.0)


def test_sample_batch_steps_each_touch_sample_after_every_input_stamped_by_then():
    """A drain takes each subscription's queue in turn, the touch sensor's first; the batch applies
    them in stamp order, so the step at t sees the weld board's state of t (not the one before the
    drain), an input stamped later is applied after that step, and equal stamps keep arrival order."""
    from wmm_control.step_sync import SampleBatch
    batch, seen, state = SampleBatch(), [], {}
    for t in (100, 120, 140):        # drained first: the touch samples, each a step
        batch.add(t * MS, lambda t=t: state.__setitem__('touch', t), step=True)
    for t in (90, 100, 110, 120, 130, 140, 150):   # then the weld board's queue
        batch.add(t * MS, lambda t=t: state.__setitem__('weld', t))
    batch.add(120 * MS, lambda: state.__setitem__('second', 120))
    assert len(batch) == 11
    for t, apply, step in batch.drain():
        apply()
        if step:
            seen.append((t // MS, dict(state)))
    assert [t for t, _ in seen] == [100, 120, 140]
    assert [s['weld'] for _, s in seen] == [100, 120, 140]     # the state of the step's own stamp
    assert [s['touch'] for _, s in seen] == [100, 120, 140]
    assert 'second' not in seen[0][1] and seen[1][1]['second'] == 120
    assert state['weld'] == 150 and len(batch) == 0           # the later one applied after the last step


class _Rescanning(StepSync):
    """The candidate as first written: every now-stream queue rescanned at each next_step."""

    def next_step(self, wall):
        self._cand = self._scan_candidate()
        return super().next_step(wall)


def test_the_kept_candidate_is_the_rescanned_one_for_any_arrivals():
    """StepSync keeps its candidate stamp up to date instead of rescanning the queues at each of the
    supervisor's next_step calls: the same steps, inputs, give-ups and waits for random arrivals that
    include repeats, late (out-of-order) stamps, losses, resets and the give-up clock."""
    import random
    rng = random.Random(11)
    for trial in range(300):
        a, b = StepSync(NOW, PREV, 0.3), _Rescanning(NOW, PREV, 0.3)
        wall, log_a, log_b = 0.0, [], []
        for _ in range(rng.randint(1, 60)):
            r = rng.random()
            if r < 0.03:
                a.reset()
                b.reset()
                continue
            stream = rng.choice(NOW + PREV)
            t = rng.randint(0, 12) * 10 * MS
            a.add(stream, t, lambda s=stream, t=t: log_a.append((s, t)))
            b.add(stream, t, lambda s=stream, t=t: log_b.append((s, t)))
            wall += rng.choice((0.0, 0.1, 0.4))
            while True:
                ka, kb = a.next_step(wall), b.next_step(wall)
                assert ka == kb, trial
                if ka is None:
                    break
                for fn in a.take(ka):
                    fn()
                for fn in b.take(kb):
                    fn()
                log_a.append(('step', ka))
                log_b.append(('step', kb))
        assert log_a == log_b and a.gave_up == b.gave_up and a._waiting == b._waiting, trial
