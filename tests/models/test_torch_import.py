"""The PyTorch import path: TorchBaseDepthNet (random weights) converted into BaseDepthNet
computes the same depth within float32 tolerance."""

import numpy as np
import pytest

from gr_jax.models.base_network import BaseNetConfig
from gr_jax.models.depth_model import DepthModel, FlaxDepthNetwork
from gr_jax.models.torch_import import base_rename, convert_leaf, from_torch_state_dict

torch = pytest.importorskip("torch")

from gr_jax.models.torch_reference import TorchBaseDepthNet  # noqa: E402

CFG = BaseNetConfig(height=32, width=64, stem_width=8, stage_widths=(8, 16, 16, 16),
                    stage_blocks=(1, 2, 1, 1), decoder_widths=(8, 8, 16, 16), guide_width=8,
                    norm_groups=4)


@pytest.fixture(scope="module")
def pair():
    torch.manual_seed(0)
    torch.set_num_threads(1)
    ref = TorchBaseDepthNet(CFG).eval()
    with torch.no_grad():  # larger-than-default random weights: every branch matters
        for p in ref.parameters():
            p.add_(0.1 * torch.randn_like(p))
    net = FlaxDepthNetwork(CFG)
    return ref, net, from_torch_state_dict(net, ref.state_dict())


def test_converted_weights_match_pytorch(pair):
    ref, net, params = pair
    x = np.random.default_rng(0).uniform(0, 1, (2, CFG.height, CFG.width, 3)).astype(np.float32)
    with torch.no_grad():
        want = ref(torch.from_numpy(x).permute(0, 3, 1, 2)).numpy()
    got = np.asarray(net.apply(params, x))
    assert got.shape == want.shape == (2, CFG.height, CFG.width)
    assert np.std(np.log(want)) > 0.05  # not a constant map (the test could not fail)
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-5)


def test_converted_model_saves_and_loads(pair, tmp_path):
    ref, net, params = pair
    DepthModel(net, params).save(tmp_path / "imported", source="torch")
    loaded = DepthModel.load(tmp_path / "imported")
    x = np.random.default_rng(1).uniform(0, 1, (1, CFG.height, CFG.width, 3)).astype(np.float32)
    np.testing.assert_allclose(np.asarray(loaded.predict(x)), np.asarray(net.apply(params, x)),
                               rtol=2e-5)  # separately compiled: not bit-equal


def test_mismatches_are_named(pair):
    ref, net, _ = pair
    sd = dict(ref.state_dict())
    sd.pop("decoder.head.weight")
    with pytest.raises(KeyError, match="decoder.head.weight"):
        from_torch_state_dict(net, sd)
    sd = dict(ref.state_dict(), extra=torch.zeros(1))
    with pytest.raises(ValueError, match="extra"):
        from_torch_state_dict(net, sd)
    sd = dict(ref.state_dict())
    sd["decoder.head.bias"] = torch.zeros(2)
    with pytest.raises(ValueError, match="decoder.head.bias"):
        from_torch_state_dict(net, sd)


def test_leaf_conventions():
    w = np.arange(2 * 3 * 5 * 7, dtype=np.float32).reshape(2, 3, 5, 7)
    k = convert_leaf("kernel", w, (5, 7, 3, 2))
    assert k[4, 6, 2, 1] == w[1, 2, 4, 6]
    assert convert_leaf("kernel", np.ones((4, 3)), (3, 4)).shape == (3, 4)
    assert base_rename(("encoder", "stage1_0", "GroupNorm_1")) == "encoder.stage1_0.norm1"
