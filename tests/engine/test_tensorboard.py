"""The engine's TensorBoard curves: TensorBoard's record format, read back by TensorBoard itself."""

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.compat.tensorflow_stub.pywrap_tensorflow import masked_crc32c as tensorboard_crc

from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.tensorboard import masked_crc32c, write_curves
from crl_sb3.envs.metrics import METRICS, MODES


def test_the_checksum_is_tensorboards():
    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 8, 12, 100, 1000):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert masked_crc32c(data) == tensorboard_crc(data)


def test_curves_read_back_with_tensorboards_reader(tmp_path):
    result = run([RunSpec("rl", seed=0, epochs=5, episodes_per_epoch=4, eval_episodes=3)])
    folder = write_curves(result, 0, tmp_path, "rl_seed0")
    acc = EventAccumulator(str(folder))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert {"crl/w_rl", "crl/w_dag"} | {f"crl/eval/{m}/{k}" for m in MODES for k in METRICS} == set(tags)
    events = acc.Scalars("crl/eval/rl_only/mean_return")
    assert [e.step for e in events] == list(range(5))
    np.testing.assert_allclose([e.value for e in events], result.metric("mean_return")[0], rtol=1e-6)
    second = write_curves(result, 0, tmp_path, "rl_seed0")  # a second file beside the first, not over it
    assert second == folder and len(list(folder.glob("events.out.tfevents.*"))) == 2
