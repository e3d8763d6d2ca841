"""The emphasis projection (gmd_ros.models.projection): Eq. 4's matrix, its inverse and layouts, and
the orthogonal basis the shipped model uses."""
import numpy as np
import pytest
import torch

from gmd_ros.models.projection import EmphasisProjection


def test_emphasis_projection():
    p = EmphasisProjection(263, c=10.0, seed=0)
    A = p.A.double()
    g = torch.Generator().manual_seed(0)
    raw = torch.randn(263, 263, generator=g, dtype=torch.float64)
    expect = raw.clone()
    expect[:3] *= 10
    expect /= np.sqrt(263 - 3 + 3 * 100)
    assert torch.allclose(A, expect.float().double())
    assert torch.allclose(p.A.double() @ p.A_inv.double(), torch.eye(263, dtype=torch.float64), atol=1e-4)
    x = torch.randn(5, 40, 263)
    assert torch.allclose(p.unproject(p.project(x)), x, atol=1e-3)
    # unit variance is kept (x @ A for white x)
    assert abs(p.project(torch.randn(4000, 263)).var().item() - 1.0) < 0.05
    # channel-first layout and numpy
    xc = x.transpose(1, 2)
    assert torch.allclose(p.project(xc, channel_dim=1), p.project(x).transpose(1, 2), atol=1e-5)
    assert isinstance(p.project(x.numpy()), np.ndarray)
    assert torch.equal(EmphasisProjection(seed=0).A, p.A) and not torch.equal(EmphasisProjection(seed=1).A, p.A)
    assert set(p.state_dict()) == {"A", "A_inv"}


def test_orthogonal_emphasis_projection_is_well_conditioned():
    """The shipped basis: condition number exactly c, unit variance kept, exact inverse; the
    published Gaussian basis is badly conditioned (why the shipped model does not use it)."""
    import torch

    from gmd_ros.models.projection import EmphasisProjection

    ortho = EmphasisProjection(c=10.0, basis="orthogonal")
    s = torch.linalg.svdvals(ortho.A.double())
    assert float(s.max() / s.min()) == pytest.approx(10.0, rel=1e-4)
    x = torch.randn(4000, 263, generator=torch.Generator().manual_seed(0))
    assert float(ortho.project(x).var()) == pytest.approx(1.0, abs=0.05)
    assert torch.allclose(ortho.unproject(ortho.project(x)), x, atol=1e-4)
    # the trajectory rows weigh c times more in every projected value
    norms = ortho.A.double().norm(dim=1)
    assert float(norms[:3].mean() / norms[3:].mean()) == pytest.approx(10.0, rel=1e-4)
    gauss = EmphasisProjection(c=10.0, basis="gaussian")
    sg = torch.linalg.svdvals(gauss.A.double())
    assert float(sg.max() / sg.min()) > 1000.0
    with pytest.raises(ValueError, match="basis"):
        EmphasisProjection(basis="identity")
