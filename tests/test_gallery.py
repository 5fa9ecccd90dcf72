"""The gallery page (`shadie gallery`, `make demo`): every shipped shader's picture and
source, Table 1's first, a movie of the dose shader, links that resolve from disk."""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path

import imageio.v3 as iio
import pytest

from shadie_ti.cli import main
from shadie_ti.offline.gallery import TABLE1, caption, shaders_in_order

SHADERS = Path(__file__).parent.parent / "shaders"


class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images: list[str] = []
        self.headings: list[str] = []
        self._in_h3 = False

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        self._in_h3 = self._in_h3 or tag == "h3"

    def handle_endtag(self, tag):
        self._in_h3 = self._in_h3 and tag != "h3"

    def handle_data(self, data):
        if self._in_h3 and data.strip():
            self.headings.append(data.strip())
            self._in_h3 = False  # the label only, not the tag after it


@pytest.fixture(scope="module")
def gallery(sample_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("gallery") / "site"
    assert main(["gallery", str(out), "--shaders", str(SHADERS), "--data", str(sample_data),
                 "--size", "20", "--movie-size", "16", "--movie-seconds", "0.5"]) == 0
    return out


def test_every_shader_is_on_the_page_with_its_picture(gallery):
    text = (gallery / "index.html").read_text(encoding="utf-8")
    page = Page()
    page.feed(text)
    names = sorted(p.name for p in SHADERS.glob("*.py"))
    for name in names:
        assert name in text
        assert f"images/{Path(name).stem}.png" in page.images
        # its source, escaped, is on the page
        first_code = next(line for line in (SHADERS / name).read_text().splitlines()
                          if line and not line.startswith("#"))
        assert first_code.replace("'", "&#x27;") in text
    assert "images/dose4d_cut.gif" in page.images
    assert "images/dvh_thorax_export.png" in page.images  # the sample export's DVH
    for src in page.images:  # relative links that resolve from disk, no server
        assert not src.startswith(("/", "http")) and (gallery / src).is_file(), src
        if not src.startswith("images/dvh_"):  # a plot of its own size
            assert iio.imread(gallery / src, index=0).shape[:2] in ((20, 20), (16, 16))
    assert len(iio.imread(gallery / "images/dose4d_cut.gif", index=None)) == 4  # 0.5 s at 8 fps
    assert not (gallery / "images" / "dose4d_cut.gif.parts").exists()


def test_table1_comes_first_in_the_papers_order(gallery):
    page = Page()
    page.feed((gallery / "index.html").read_text(encoding="utf-8"))
    labels = page.headings
    table1 = [label for _, label in TABLE1]
    # the movie's card first, then Table 1 in order, then the radiation oncology ones,
    # then the sample export's DVH
    assert labels[1:1 + len(table1)] == table1
    assert set(labels[1 + len(table1):-1]) == {"dose_std", "lq_survival", "dose_margin"}
    assert labels[-1] == "DVH"
    assert [p.name for p, _, t in shaders_in_order(SHADERS) if t] == [n for n, _ in TABLE1]


def test_captions_are_the_first_sentence_of_the_opening_comment():
    assert caption("# One thing (paper, section 4.1).\n# More.\nct = 1\n") == \
        "One thing (paper, section 4.1)."
    assert caption("# Spread over the cycle, computed\n# in the shader: large.\nx = 1") == \
        "Spread over the cycle, computed in the shader."
    assert caption("ct = 1\n") == ""


def test_a_missing_shader_folder_is_one_line(tmp_path, capsys):
    assert main(["gallery", str(tmp_path / "g"), "--shaders", str(tmp_path / "none")]) == 1
    assert "is not a folder of shaders" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()
