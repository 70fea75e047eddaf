"""campaigns.figures: the headless figure and its PNG, shared by the 2-D and the 3-D plots."""

from __future__ import annotations

from PIL import Image

from nspi_sym.campaigns import plots, robot_plots
from nspi_sym.campaigns.figures import COLORS, DPI, new_figure, save_png


def test_a_figure_is_written_as_a_png_of_its_size_in_a_new_folder(tmp_path):
    fig = new_figure(3.0, 2.0, layout=None)
    fig.add_subplot().plot([0, 1], [0, 1], color=COLORS["pi"])
    out = save_png(fig, tmp_path / "deeper" / "line.png")
    assert out == tmp_path / "deeper" / "line.png"
    with Image.open(out) as image:
        assert image.format == "PNG" and image.size == (3 * DPI, 2 * DPI)
    assert new_figure().get_size_inches().tolist() == [7.0, 4.5]


def test_both_plot_modules_draw_with_the_same_colours():
    assert plots.COLORS is robot_plots.COLORS is COLORS
