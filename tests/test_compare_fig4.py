"""Figure 4 (and the other images) of the shared compare run."""

import matplotlib.image


def test_figures_are_images_with_content(compared):
    _, out, _ = compared
    for name in ("fig4.png", "fig5.png", "baseline/snapshots.png"):
        image = matplotlib.image.imread(out / name)
        assert image.ndim == 3 and image.shape[0] > 40 and image.shape[1] > 40, name
        assert image[..., :3].std() > 0.05, name
