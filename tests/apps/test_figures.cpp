// Figures as a reader meets them: both files exist, have the promised size, show the data where
// the layout says, and a failed write leaves earlier files alone.
#include "apps/figures.hpp"

#include <cairo.h>
#include <gtest/gtest.h>

#include <sys/resource.h>

#include <cmath>
#include <csignal>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace {

namespace fs = std::filesystem;
using orni::app::Figure;
using orni::app::Frame;
using orni::app::Polygon3;
using orni::app::Rgb;
using orni::app::Series;
using orni::app::StripLayout;

class Figures : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_fig_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string stem(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

std::string slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::uint32_t be32(const std::string& s, std::size_t at) {
  std::uint32_t v = 0;
  for (std::size_t k = 0; k < 4; ++k) v = (v << 8) | static_cast<unsigned char>(s[at + k]);
  return v;
}

// A PNG read back with cairo: opaque pixels as 0..255 channels.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint32_t> argb;  // row-major
  struct Px {
    int r, g, b;
  };
  Px at(int x, int y) const {
    const std::uint32_t v = argb[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                                 static_cast<std::size_t>(x)];
    return {static_cast<int>((v >> 16) & 0xff), static_cast<int>((v >> 8) & 0xff),
            static_cast<int>(v & 0xff)};
  }
  bool white(int x, int y) const {
    const Px p = at(x, y);
    return p.r == 255 && p.g == 255 && p.b == 255;
  }
};

Image read_png(const std::string& path) {
  cairo_surface_t* s = cairo_image_surface_create_from_png(path.c_str());
  Image img;
  if (cairo_surface_status(s) == CAIRO_STATUS_SUCCESS) {
    cairo_surface_flush(s);
    img.width = cairo_image_surface_get_width(s);
    img.height = cairo_image_surface_get_height(s);
    const int stride = cairo_image_surface_get_stride(s);
    const unsigned char* data = cairo_image_surface_get_data(s);
    for (int y = 0; y < img.height; ++y) {
      const auto* row = reinterpret_cast<const std::uint32_t*>(data + y * stride);
      img.argb.insert(img.argb.end(), row, row + img.width);
    }
  }
  cairo_surface_destroy(s);
  return img;
}

TEST_F(Figures, WritesSvgAndPngOfTheFiguresSize) {
  Figure fig;
  fig.title = "height";
  fig.x_label = "time (s)";
  fig.y_label = "z (m)";
  fig.width_px = 640;
  fig.height_px = 360;
  Series s;
  s.label = "z";
  for (int i = 0; i <= 100; ++i) {
    s.x.push_back(0.01 * i);
    s.y.push_back(std::sin(0.1 * i));
  }
  fig.series.push_back(s);
  orni::app::write_figure(fig, stem("f"));

  const std::string png = slurp(stem("f") + ".png");
  ASSERT_GE(png.size(), 24u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(be32(png, 8), 13u);
  EXPECT_EQ(png.substr(12, 4), "IHDR");
  EXPECT_EQ(be32(png, 16), 640u);
  EXPECT_EQ(be32(png, 20), 360u);

  const std::string svg = slurp(stem("f") + ".svg");
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("<svg"), std::string::npos);
  EXPECT_NE(svg.find("width=\"640px\""), std::string::npos) << svg.substr(0, 400);
  EXPECT_NE(svg.find("height=\"360px\""), std::string::npos);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);  // complete document

  EXPECT_FALSE(fs::exists(stem("f") + ".svg.tmp"));
  EXPECT_FALSE(fs::exists(stem("f") + ".png.tmp"));
}

TEST_F(Figures, HorizontalLineLandsOnTheMappedRow) {
  Figure fig;
  fig.title = "flat";
  fig.x_label = "x (m)";
  fig.y_label = "y (m)";
  fig.x_range = {{0.0, 10.0}};
  fig.y_range = {{0.0, 10.0}};
  Series s;
  s.x = {0.0, 10.0};
  s.y = {3.7, 3.7};  // not a tick value, so nothing else is drawn on that row
  s.colour = Rgb{1, 0, 0};
  fig.series.push_back(s);
  orni::app::write_figure(fig, stem("line"));

  const auto L = orni::app::layout_figure(fig);
  // The documented layout: title band 40 px, bottom margin 53 px, fixed ranges end to end.
  EXPECT_EQ(L.top_px, 40);
  EXPECT_EQ(L.bottom_px, 500 - 53);
  EXPECT_DOUBLE_EQ(L.to_px_y(0), L.bottom_px);
  EXPECT_DOUBLE_EQ(L.to_px_y(10), L.top_px);
  EXPECT_DOUBLE_EQ(L.to_px_x(0), L.left_px);
  EXPECT_DOUBLE_EQ(L.to_px_x(10), L.right_px);
  EXPECT_DOUBLE_EQ(L.to_px_y(5), 0.5 * (L.top_px + L.bottom_px));
  const Image img = read_png(stem("line") + ".png");
  ASSERT_EQ(img.width, 800);
  ASSERT_EQ(img.height, 500);
  const int row = static_cast<int>(std::floor(L.to_px_y(3.7)));
  const int far_row = static_cast<int>(std::floor(L.to_px_y(7.0)));
  ASSERT_GT(row, L.top_px);
  ASSERT_LT(row, L.bottom_px);
  int checked = 0;
  for (double xd : {0.5, 2.9, 5.1, 7.3, 9.5}) {
    const int col = static_cast<int>(std::floor(L.to_px_x(xd)));
    const auto p = img.at(col, row);
    EXPECT_GT(p.r, 200) << "col " << col;  // red, at least 3/4 covered by the 1.5 px line
    EXPECT_LT(p.g, 90) << "col " << col;
    EXPECT_LT(p.b, 90) << "col " << col;
    EXPECT_TRUE(img.white(col, far_row)) << "col " << col;
    EXPECT_TRUE(img.white(col, row - 4)) << "col " << col;
    EXPECT_TRUE(img.white(col, row + 4)) << "col " << col;
    ++checked;
  }
  EXPECT_EQ(checked, 5);
  // The frame sits just outside the plot area: dark at left_px - 1, white inside.
  const auto frame = img.at(static_cast<int>(L.left_px) - 1, far_row);
  EXPECT_LT(frame.r + frame.g + frame.b, 100);
}

TEST_F(Figures, DefaultColourIsThePaletteAndPointsAreCircles) {
  Figure fig;
  fig.x_range = {{0.0, 1.0}};
  fig.y_range = {{0.0, 1.0}};
  Series s;
  s.style = Series::Style::points;
  s.x = {0.33};
  s.y = {0.61};
  fig.series.push_back(s);
  orni::app::write_figure(fig, stem("pt"));
  const auto L = orni::app::layout_figure(fig);
  const Image img = read_png(stem("pt") + ".png");
  const int cx = static_cast<int>(std::floor(L.to_px_x(0.33)));
  const int cy = static_cast<int>(std::floor(L.to_px_y(0.61)));
  const auto p = img.at(cx, cy);
  const Rgb c = orni::app::palette_colour(0);
  EXPECT_NEAR(p.r, 255 * c.r, 40);
  EXPECT_NEAR(p.g, 255 * c.g, 40);
  EXPECT_NEAR(p.b, 255 * c.b, 40);
  EXPECT_TRUE(img.white(cx + 6, cy));  // a small circle, radius 2 px
  EXPECT_TRUE(img.white(cx, cy - 6));
}

TEST(NiceTicks, ExactValues) {
  using orni::app::nice_ticks;
  auto t = nice_ticks(0, 9.3);
  EXPECT_EQ(t.step, 2.0);
  EXPECT_EQ(t.values, (std::vector<double>{0, 2, 4, 6, 8}));

  t = nice_ticks(0, 10);
  EXPECT_EQ(t.step, 2.0);
  EXPECT_EQ(t.values, (std::vector<double>{0, 2, 4, 6, 8, 10}));

  t = nice_ticks(-0.013, 0.021);
  EXPECT_EQ(t.step, 0.01);
  EXPECT_EQ(t.values, (std::vector<double>{-0.01, 0, 0.01, 0.02}));

  t = nice_ticks(-0.013, 0.021, 7);  // 0.034 / 7 = 0.00486 -> 0.005
  EXPECT_EQ(t.step, 0.005);
  EXPECT_EQ(t.values,
            (std::vector<double>{-0.01, -0.005, 0, 0.005, 0.01, 0.015, 0.02}));

  t = nice_ticks(0, 1);  // decimals exactly the nearest doubles: 0.6, not 3 * 0.2
  EXPECT_EQ(t.step, 0.2);
  EXPECT_EQ(t.values, (std::vector<double>{0, 0.2, 0.4, 0.6, 0.8, 1.0}));

  t = nice_ticks(1234, 98765, 4);  // 24382.75 -> 50000
  EXPECT_EQ(t.step, 50000.0);
  EXPECT_EQ(t.values, (std::vector<double>{50000}));

  t = nice_ticks(-7.5, -2.5, 5);  // a zero tick is +0, negative ranges work
  EXPECT_EQ(t.values, (std::vector<double>{-7, -6, -5, -4, -3}));

  EXPECT_TRUE(nice_ticks(1, 1).values.empty());
  EXPECT_TRUE(nice_ticks(2, 1).values.empty());
  EXPECT_TRUE(nice_ticks(0, std::numeric_limits<double>::infinity()).values.empty());
  EXPECT_FALSE(std::signbit(nice_ticks(-1, 1).values[2]));
}

TEST_F(Figures, AutomaticRangesHaveAMarginAndNiceTicks) {
  Figure fig;
  Series s;
  s.x = {0, 100};
  s.y = {-1, 1};
  fig.series.push_back(s);
  const auto L = orni::app::layout_figure(fig);
  EXPECT_DOUBLE_EQ(L.x.first, -4);
  EXPECT_DOUBLE_EQ(L.x.second, 104);
  EXPECT_DOUBLE_EQ(L.y.first, -1.08);
  EXPECT_DOUBLE_EQ(L.y.second, 1.08);
  ASSERT_FALSE(L.x_ticks.values.empty());
  EXPECT_EQ(L.x_ticks.values.front(), 0);
  EXPECT_EQ(L.x_ticks.values.back(), 100);
  EXPECT_TRUE(L.has_data);
}

TEST_F(Figures, NonFinitePointsAreSkipped) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  Figure fig;
  Series line, pts;
  line.label = "line";
  line.x = {0, 1, 2, nan, 4, 5, inf};
  line.y = {0, 1, nan, 3, 4, -inf, 6};
  pts.label = "points";
  pts.style = Series::Style::points;
  pts.x = {nan, 1, 2};
  pts.y = {1, inf, 2};
  fig.series = {line, pts};
  const auto L = orni::app::layout_figure(fig);
  // Only finite (x, y) pairs count for the ranges: x in {0, 1, 4, 2}, y in {0, 1, 4, 2}.
  EXPECT_DOUBLE_EQ(L.x.first, -0.16);
  EXPECT_DOUBLE_EQ(L.x.second, 4.16);
  EXPECT_NO_THROW(orni::app::write_figure(fig, stem("nan")));
  EXPECT_TRUE(fs::exists(stem("nan") + ".svg"));
  EXPECT_GT(read_png(stem("nan") + ".png").width, 0);
}

TEST_F(Figures, EmptyFigureStillRendersAxes) {
  Figure fig;
  fig.title = "nothing yet";
  fig.x_label = "generation";
  fig.y_label = "fitness (m)";
  orni::app::write_figure(fig, stem("empty"));
  const Image img = read_png(stem("empty") + ".png");
  ASSERT_EQ(img.width, 800);
  const auto L = orni::app::layout_figure(fig);
  EXPECT_FALSE(L.has_data);
  EXPECT_FALSE(L.x_ticks.values.empty());
  // The frame is drawn.
  const auto p = img.at(static_cast<int>(L.left_px) - 1, static_cast<int>(L.top_px) + 10);
  EXPECT_LT(p.r + p.g + p.b, 100);

  Figure all_nan;
  Series s;
  s.x = {std::nan("")};
  s.y = {1};
  all_nan.series.push_back(s);
  all_nan.series.push_back(Series{});  // an empty series
  EXPECT_NO_THROW(orni::app::write_figure(all_nan, stem("all_nan")));
  EXPECT_FALSE(orni::app::layout_figure(all_nan).has_data);
}

TEST_F(Figures, MalformedFiguresAreRejected) {
  Figure fig;
  Series s;
  s.x = {1, 2};
  s.y = {1};
  fig.series.push_back(s);
  EXPECT_THROW(orni::app::write_figure(fig, stem("bad")), std::invalid_argument);
  Figure range;
  range.x_range = {{1.0, 1.0}};
  EXPECT_THROW(orni::app::write_figure(range, stem("bad")), std::invalid_argument);
  Figure tiny;
  tiny.width_px = 10;
  EXPECT_THROW(orni::app::write_figure(tiny, stem("bad")), std::invalid_argument);
  EXPECT_FALSE(fs::exists(stem("bad") + ".svg"));
  EXPECT_FALSE(fs::exists(stem("bad") + ".png"));
}

// Its speed is a benchmark's business; here: a large scatter renders to both files, bounded.
TEST_F(Figures, ThirtyThousandPointScatterRendersBothFiles) {
  Figure fig;
  fig.title = "fitness";
  for (int k = 0; k < 3; ++k) {
    Series s;
    s.label = "run " + std::to_string(k);
    s.style = Series::Style::points;
    for (int i = 0; i < 10000; ++i) {
      s.x.push_back(i / 100);
      s.y.push_back(std::sin(i * 0.37 + k) * (1 + i / 5000.0));
    }
    fig.series.push_back(s);
  }
  orni::app::write_figure(fig, stem("scatter"));
  EXPECT_GT(fs::file_size(stem("scatter") + ".png"), 1000u);
  EXPECT_LT(fs::file_size(stem("scatter") + ".svg"), 20u * 1000 * 1000);
}

TEST_F(Figures, UnwritablePathThrowsOneLine) {
  Figure fig;
  const std::string bad = (dir_ / "no_such_dir" / "f").string();
  try {
    orni::app::write_figure(fig, bad);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos);
    EXPECT_NE(msg.find("no_such_dir"), std::string::npos) << msg;
  }
  EXPECT_THROW(orni::app::write_strip({}, "x", bad), std::runtime_error);
}

// Root ignores permissions, so a failure is made by a directory squatting on a .tmp name.
// Entries of `dir` whose name starts with `prefix` (the hidden temporaries of a figure).
std::vector<std::string> entries_starting(const fs::path& dir, const std::string& prefix) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n.rfind(prefix, 0) == 0) out.push_back(n);
  }
  return out;
}

// A write that fails (the file-size limit, which binds root too, stops the SVG or only the PNG)
// leaves both old files as they were and no temporary behind.
TEST_F(Figures, FailedWriteKeepsOldFilesAndLeavesNoTmp) {
  Figure fig;
  fig.title = "old";
  orni::app::write_figure(fig, stem("f"));
  const std::string old_svg = slurp(stem("f") + ".svg");
  const std::string old_png = slurp(stem("f") + ".png");

  fig.title = "new, longer title";
  Series s;
  s.x = {0, 1};
  s.y = {0, 1};
  fig.series.push_back(s);
  orni::app::write_figure(fig, stem("probe"));
  const auto svg_size = fs::file_size(stem("probe") + ".svg");
  const auto png_size = fs::file_size(stem("probe") + ".png");
  std::vector<rlim_t> limits = {64};  // the SVG fails
  if (svg_size < png_size) limits.push_back((svg_size + png_size) / 2);  // only the PNG fails
  struct rlimit was {};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &was), 0);
  std::signal(SIGXFSZ, SIG_IGN);
  for (rlim_t limit : limits) {
    SCOPED_TRACE(limit);
    struct rlimit small = was;
    small.rlim_cur = limit;
    ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
    EXPECT_THROW(orni::app::write_figure(fig, stem("f")), std::runtime_error);
    ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &was), 0);
    EXPECT_EQ(slurp(stem("f") + ".svg"), old_svg);
    EXPECT_EQ(slurp(stem("f") + ".png"), old_png);
    EXPECT_TRUE(entries_starting(dir_, ".f.").empty());
  }
  std::signal(SIGXFSZ, SIG_DFL);
  orni::app::write_figure(fig, stem("f"));
  EXPECT_NE(slurp(stem("f") + ".svg"), old_svg);
  EXPECT_NE(slurp(stem("f") + ".png"), old_png);
  EXPECT_TRUE(entries_starting(dir_, ".f.").empty());
}

// A symlink planted at the names the writer once used (f.svg.tmp, f.png.tmp) is never followed:
// its target stays as it was.
TEST_F(Figures, APlantedSymlinkAtAnOldTemporaryNameIsNeverFollowed) {
  const std::string victim = stem("victim.txt");
  { std::ofstream(victim) << "keep me"; }
  fs::create_symlink(victim, stem("f") + ".svg.tmp");
  fs::create_symlink(victim, stem("f") + ".png.tmp");
  Figure fig;
  fig.title = "t";
  orni::app::write_figure(fig, stem("f"));
  EXPECT_EQ(slurp(victim), "keep me");
  EXPECT_NE(slurp(stem("f") + ".svg").find("<svg"), std::string::npos);
  EXPECT_TRUE(fs::is_symlink(stem("f") + ".svg.tmp"));  // not ours: left alone
}

// A square wing of 0.4 m flapping about the x axis through the origin.
Polygon3 flapping_square(double angle_rad, int colour) {
  Polygon3 p;
  p.colour = colour;
  const double c = std::cos(angle_rad), s = std::sin(angle_rad);
  for (auto [x, r] : std::initializer_list<std::pair<double, double>>{
           {-0.2, 0.0}, {0.2, 0.0}, {0.2, 0.4}, {-0.2, 0.4}})
    p.points.push_back({x, r * c, r * s});
  return p;
}

TEST_F(Figures, StripHasOneSquarePerFrame) {
  std::vector<Frame> frames;
  for (int i = 0; i < 3; ++i)
    frames.push_back({{flapping_square(-0.6 + 0.6 * i, 2)}, "t = 0." + std::to_string(i) + " s"});
  orni::app::write_strip(frames, "flap cycle", stem("strip"));
  const Image img = read_png(stem("strip") + ".png");
  EXPECT_EQ(img.width, 3 * StripLayout::frame_px);
  EXPECT_EQ(img.height, StripLayout::title_px + StripLayout::frame_px + StripLayout::caption_px);
  const std::string svg = slurp(stem("strip") + ".svg");
  EXPECT_NE(svg.find("width=\"900px\""), std::string::npos);
  // Each frame's square has ink, and the frames differ (the wing moves on a common scale).
  std::vector<std::vector<bool>> ink(3);
  for (int i = 0; i < 3; ++i) {
    int count = 0;
    for (int y = StripLayout::title_px; y < StripLayout::title_px + StripLayout::frame_px; ++y)
      for (int x = 1; x < StripLayout::frame_px; ++x) {
        const bool on = !img.white(i * StripLayout::frame_px + x, y);
        ink[static_cast<std::size_t>(i)].push_back(on);
        count += on;
      }
    EXPECT_GT(count, 500) << "frame " << i;
  }
  EXPECT_NE(ink[0], ink[1]);
  EXPECT_NE(ink[1], ink[2]);
  EXPECT_FALSE(fs::exists(stem("strip") + ".png.tmp"));
}

TEST_F(Figures, StripPaintsNearOverFar) {
  // Two squares facing the camera, concentric on screen; the near one is smaller.
  const auto d = orni::app::strip_view_direction();
  auto square = [&](double half, double toward_camera_m, int colour) {
    // Screen right and up for this camera, from strip_view of the unit axes.
    const auto vx = orni::app::strip_view({1, 0, 0});
    const auto vy = orni::app::strip_view({0, 1, 0});
    const auto vz = orni::app::strip_view({0, 0, 1});
    const std::array<double, 3> right{vx.right_m, vy.right_m, vz.right_m};
    const std::array<double, 3> up{vx.up_m, vy.up_m, vz.up_m};
    Polygon3 p;
    p.colour = colour;
    for (auto [a, b] : std::initializer_list<std::pair<double, double>>{
             {-1.0, -1.0}, {1.0, -1.0}, {1.0, 1.0}, {-1.0, 1.0}}) {
      std::array<double, 3> q{};
      for (std::size_t k = 0; k < 3; ++k)
        q[k] = half * (a * right[k] + b * up[k]) - toward_camera_m * d[k];
      p.points.push_back(q);
    }
    return p;
  };
  const Polygon3 far = square(0.5, 0.0, 0);   // blue
  const Polygon3 near = square(0.2, 1.0, 1);  // vermillion
  ASSERT_LT(orni::app::strip_view(near.points[0]).depth_m,
            orni::app::strip_view(far.points[0]).depth_m);
  const int cx = StripLayout::frame_px / 2, cy = StripLayout::title_px + StripLayout::frame_px / 2;
  // Listed near first, so only the depth sort can put it on top.
  orni::app::write_strip({Frame{{near, far}, "near first"}}, "", stem("a"));
  orni::app::write_strip({Frame{{far, near}, "far first"}}, "", stem("b"));
  for (const char* name : {"a", "b"}) {
    const auto p = read_png(stem(name) + ".png").at(cx, cy);
    // vermillion over (blue over white) = (171, 138, 108); the wrong order gives (117, 143, 153).
    EXPECT_NEAR(p.r, 171, 12) << name;
    EXPECT_NEAR(p.b, 108, 12) << name;
  }
}

TEST_F(Figures, EmptyStripRenders) {
  orni::app::write_strip({}, "no frames yet", stem("e"));
  const Image img = read_png(stem("e") + ".png");
  EXPECT_EQ(img.width, StripLayout::frame_px);
  Frame degenerate;
  degenerate.polygons.push_back({{{0, 0, 0}}, 0});                         // one point: skipped
  degenerate.polygons.push_back({{{0, 0, 0}, {std::nan(""), 0, 0}, {1, 1, 1}}, 1});  // skipped
  EXPECT_NO_THROW(orni::app::write_strip({degenerate}, "", stem("d")));
  EXPECT_THROW(orni::app::write_strip(std::vector<Frame>(StripLayout::max_frames + 1), "",
                                      stem("many")),
               std::invalid_argument);
}

}  // namespace

// ---- issue 16: legends beside the data, whole generation ticks, error bars, the strip's key --

namespace {

// Three labelled series that fill the plot corner to corner, the top right included (where the
// legend used to sit, over the best-of-generation line).
Figure corner_to_corner() {
  Figure fig;
  fig.title = "fitness";
  fig.x_label = "generation";
  fig.y_label = "fitness (m)";
  fig.x_range = {{0.0, 10.0}};
  fig.y_range = {{0.0, 10.0}};
  for (int k = 0; k < 3; ++k) {
    Series s;
    s.label = k == 0 ? "individual" : (k == 1 ? "exploded (fitness 0)" : "best of generation");
    s.x = {0.0, 10.0};
    s.y = {9.8 - k * 0.1, 9.8 - k * 0.1};  // along the top edge
    s.colour = Rgb{k == 0 ? 1.0 : 0.0, k == 1 ? 1.0 : 0.0, k == 2 ? 1.0 : 0.0};
    fig.series.push_back(s);
  }
  return fig;
}

}  // namespace

TEST_F(Figures, TheLegendSitsBesideThePlotAndNeverOverData) {
  const Figure fig = corner_to_corner();
  orni::app::write_figure(fig, stem("legend"));
  const auto L = orni::app::layout_figure(fig);
  ASSERT_GT(L.legend_w_px, 0);
  EXPECT_GE(L.legend_x_px, L.right_px + 2);  // its column starts right of the plot's frame
  EXPECT_LE(L.legend_x_px + L.legend_w_px, 800 - 1);
  EXPECT_GE(L.legend_y_px, L.top_px);
  // The best-of-generation line (blue, drawn last) shows at the plot's top-right corner.
  const Image img = read_png(stem("legend") + ".png");
  const int row = static_cast<int>(std::floor(L.to_px_y(9.6)));
  for (int col = static_cast<int>(L.right_px) - 60; col < static_cast<int>(L.right_px) - 2; col += 7) {
    const auto p = img.at(col, row);
    EXPECT_GT(p.b, 200) << col;
    EXPECT_LT(p.r + p.g, 120) << col;
  }
  // The legend's text is drawn in its own column (not white there).
  int ink = 0;
  for (int y = static_cast<int>(L.legend_y_px) + 2; y < L.legend_y_px + L.legend_h_px - 2; ++y)
    for (int x = static_cast<int>(L.legend_x_px) + 30; x < L.legend_x_px + L.legend_w_px - 2; ++x)
      ink += !img.white(x, y);
  EXPECT_GT(ink, 100);
  // One labelled series: no legend, the plot takes the width.
  Figure one = fig;
  one.series.resize(1);
  EXPECT_EQ(orni::app::layout_figure(one).legend_w_px, 0);
  EXPECT_GT(orni::app::layout_figure(one).right_px, L.right_px);
}

TEST_F(Figures, AWholeNumberAxisTicksOnlyAtWholeNumbers) {
  EXPECT_EQ(orni::app::nice_ticks(-0.04, 1.04, 10, 1).values, (std::vector<double>{0, 1}));
  EXPECT_EQ(orni::app::nice_ticks(-0.04, 1.04, 10).values.size(), 6u);  // 0, 0.2, ... 1
  Figure fig;
  fig.x_whole = true;
  Series s;
  s.x = {0, 1};  // a two-generation run
  s.y = {0.1, 0.3};
  fig.series.push_back(s);
  const auto L = orni::app::layout_figure(fig);
  EXPECT_EQ(L.x_ticks.values, (std::vector<double>{0, 1}));
  fig.series[0].x = {0, 137};
  for (double v : orni::app::layout_figure(fig).x_ticks.values) EXPECT_EQ(v, std::floor(v)) << v;
}

TEST_F(Figures, ErrorBarsSpanTheirSpreadAndWidenTheRange) {
  Figure fig;
  fig.x_range = {{0.0, 2.0}};
  Series s;
  s.style = Series::Style::points;
  s.x = {1.0};
  s.y = {5.0};
  s.y_err = {2.0};
  s.colour = Rgb{1, 0, 0};
  fig.series.push_back(s);
  orni::app::write_figure(fig, stem("err"));
  const auto L = orni::app::layout_figure(fig);
  EXPECT_LE(L.y.first, 3.0);
  EXPECT_GE(L.y.second, 7.0);
  const Image img = read_png(stem("err") + ".png");
  const int col = static_cast<int>(std::floor(L.to_px_x(1.0)));
  for (double y : {3.2, 4.0, 6.0, 6.8}) {
    const auto p = img.at(col, static_cast<int>(std::floor(L.to_px_y(y))));
    EXPECT_GT(p.r, 150) << y;
    EXPECT_LT(p.g, 150) << y;
  }
  EXPECT_TRUE(img.white(col, static_cast<int>(std::floor(L.to_px_y(7.0))) - 4));
  EXPECT_TRUE(img.white(col + 10, static_cast<int>(std::floor(L.to_px_y(4.0)))));
  fig.series[0].y_err = {1.0, 2.0};
  EXPECT_THROW(orni::app::layout_figure(fig), std::invalid_argument);
}

TEST_F(Figures, AStripKeyNamesItsColoursInABandOfItsOwn) {
  std::vector<Frame> frames = {{{flapping_square(0, 1)}, "t = 0 s"}};
  orni::app::write_strip(frames, "flap", stem("key"), {{1, "front wings"}, {2, "back wings"}});
  const Image img = read_png(stem("key") + ".png");
  const int band = StripLayout::title_px + StripLayout::frame_px + StripLayout::caption_px;
  EXPECT_EQ(img.height, band + StripLayout::key_px);
  // The first swatch is front-wing colour (palette 1, half transparent over white).
  const auto p = img.at(17, band + 11);
  const Rgb c = orni::app::palette_colour(1);
  EXPECT_NEAR(p.r, 255 * (0.5 + 0.5 * c.r), 20);
  EXPECT_NEAR(p.g, 255 * (0.5 + 0.5 * c.g), 20);
  EXPECT_NEAR(p.b, 255 * (0.5 + 0.5 * c.b), 20);
}

namespace {

using orni::app::HeatMap;

int channel(double v) { return static_cast<int>(std::lround(v * 255)); }

TEST_F(Figures, HeatMapCellsTakeTheirValuesColourAndEmptyCellsGrey) {
  HeatMap m;
  m.title = "repertoire";
  m.x_label = "flap frequency (Hz)";
  m.y_label = "stroke (us)";
  m.colour_label = "fitness (N)";
  m.cols = 3;
  m.rows = 2;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  m.values = {0.0, 1.0, nan,   // bottom row
              0.5, 2.0, 0.25};  // top row
  m.x = {0.25, 5.0};
  m.y = {0, 375};
  orni::app::write_heat_map(m, stem("map"));
  const Image img = read_png(stem("map") + ".png");
  ASSERT_EQ(img.width, 760);
  ASSERT_EQ(img.height, 560);
  EXPECT_TRUE(fs::exists(stem("map") + ".svg"));
  const orni::app::HeatMapLayout L = orni::app::layout_heat_map(m);
  EXPECT_EQ(L.colour, (orni::app::Range{0.0, 2.0}));
  auto expect_cell = [&](int col, int row, const Rgb& want) {
    const auto px = img.at(static_cast<int>(L.cell_x_px(col, m)), static_cast<int>(L.cell_y_px(row, m)));
    EXPECT_NEAR(px.r, channel(want.r), 1) << col << "," << row;
    EXPECT_NEAR(px.g, channel(want.g), 1) << col << "," << row;
    EXPECT_NEAR(px.b, channel(want.b), 1) << col << "," << row;
  };
  expect_cell(0, 0, orni::app::heat_colour(0.0));
  expect_cell(1, 0, orni::app::heat_colour(0.5));
  expect_cell(2, 0, orni::app::kEmptyCell);
  expect_cell(0, 1, orni::app::heat_colour(0.25));
  expect_cell(1, 1, orni::app::heat_colour(1.0));
  expect_cell(2, 1, orni::app::heat_colour(0.125));
  // The ends of the scale: viridis' dark purple and yellow.
  EXPECT_NEAR(orni::app::heat_colour(0).r, 0.267, 1e-12);
  EXPECT_NEAR(orni::app::heat_colour(1).g, 0.906, 1e-12);
  EXPECT_NEAR(orni::app::heat_colour(7).b, 0.144, 1e-12) << "clamped";
}

TEST_F(Figures, AMalformedHeatMapIsRefused) {
  HeatMap m;
  m.cols = 2;
  m.rows = 2;
  m.values = {1, 2, 3};
  EXPECT_THROW(orni::app::write_heat_map(m, stem("bad")), std::invalid_argument);
  m.values = {1, 2, 3, 4};
  m.x = {1, 1};
  EXPECT_THROW(orni::app::write_heat_map(m, stem("bad")), std::invalid_argument);
  EXPECT_FALSE(fs::exists(stem("bad") + ".png"));
}

}  // namespace
