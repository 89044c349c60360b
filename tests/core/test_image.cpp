// Image: primitives paint the right pixels, colour maps and heat maps, PNG
// files that decode back to the same pixels, errors on bad paths and sizes.
#include <catch2/catch.hpp>

#include <mpirl/core/image.hpp>

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

using mpirl::Image;
using mpirl::Rgb;

namespace {

std::filesystem::path temp_file(const std::string& name) {
    const auto dir = std::filesystem::temp_directory_path() / "mpirl_test_image";
    std::filesystem::create_directories(dir);
    return dir / name;
}

std::vector<unsigned char> read_bytes(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::uint32_t be32(const std::vector<unsigned char>& b, std::size_t at) {
    return (std::uint32_t(b[at]) << 24) | (std::uint32_t(b[at + 1]) << 16) | (std::uint32_t(b[at + 2]) << 8) |
           std::uint32_t(b[at + 3]);
}

int count(const Image& img, Rgb c) {
    int n = 0;
    for (int y = 0; y < img.height(); ++y)
        for (int x = 0; x < img.width(); ++x) n += img.pixel(x, y) == c ? 1 : 0;
    return n;
}

}  // namespace

TEST_CASE("Image: construction, fill and bounds", "[core][image]") {
    Image img(7, 5, mpirl::colors::black);
    REQUIRE(img.width() == 7);
    REQUIRE(img.height() == 5);
    REQUIRE(count(img, mpirl::colors::black) == 35);
    img.fill({1, 2, 3});
    REQUIRE(img.pixel(6, 4) == Rgb{1, 2, 3});
    REQUIRE_THROWS_AS(img.pixel(7, 0), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(img.pixel(0, -1), mpirl::InvalidArgument);
    img.set(-1, 2, mpirl::colors::red);  // drawing past the edge is clipped
    img.set(100, 100, mpirl::colors::red);
    REQUIRE(count(img, mpirl::colors::red) == 0);
    REQUIRE_THROWS_AS(Image(0, 3), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(Image(3, -2), mpirl::InvalidArgument);
    REQUIRE_THROWS_WITH(Image(Image::max_side + 1, 1), Catch::Contains("16385x1"));
}

TEST_CASE("Image: rectangles paint the pixels whose centres they contain", "[core][image]") {
    Image img(10, 8, mpirl::colors::white);
    img.fill_rect(2, 1, 5, 4, mpirl::colors::blue);  // pixels x 2..4, y 1..3
    REQUIRE(count(img, mpirl::colors::blue) == 9);
    REQUIRE(img.pixel(2, 1) == mpirl::colors::blue);
    REQUIRE(img.pixel(4, 3) == mpirl::colors::blue);
    REQUIRE(img.pixel(5, 3) == mpirl::colors::white);
    REQUIRE(img.pixel(1, 1) == mpirl::colors::white);
    REQUIRE(img.pixel(2, 4) == mpirl::colors::white);
    // Corners in reverse order, and a rectangle hanging off the image.
    img.fill({255, 255, 255});
    img.fill_rect(5, 4, 2, 1, mpirl::colors::blue);
    REQUIRE(count(img, mpirl::colors::blue) == 9);
    img.fill_rect(-100, -100, 1, 1, mpirl::colors::red);
    REQUIRE(count(img, mpirl::colors::red) == 1);
    REQUIRE(img.pixel(0, 0) == mpirl::colors::red);
    // A fractional edge: centre 2.5 is inside [2.4, 3.4), centres 1.5 and 3.5 are not.
    img.fill({255, 255, 255});
    img.fill_rect(2.4, 0, 3.4, 1, mpirl::colors::green);
    REQUIRE(count(img, mpirl::colors::green) == 1);
    REQUIRE(img.pixel(2, 0) == mpirl::colors::green);
}

TEST_CASE("Image: circles and rings", "[core][image]") {
    Image img(21, 21, mpirl::colors::white);
    img.fill_circle(10.5, 10.5, 3.0, mpirl::colors::red);
    // Pixel centres (10.5 + dx, 10.5 + dy) with dx^2 + dy^2 <= 9 for integer
    // dx, dy: the 29 lattice points of a radius-3 disc.
    REQUIRE(count(img, mpirl::colors::red) == 29);
    REQUIRE(img.pixel(10, 10) == mpirl::colors::red);
    REQUIRE(img.pixel(13, 10) == mpirl::colors::red);
    REQUIRE(img.pixel(14, 10) == mpirl::colors::white);
    REQUIRE(img.pixel(12, 12) == mpirl::colors::red);   // 2^2 + 2^2 = 8
    REQUIRE(img.pixel(13, 12) == mpirl::colors::white); // 3^2 + 2^2 = 13
    img.fill({255, 255, 255});
    img.draw_circle(10.5, 10.5, 5.0, mpirl::colors::blue, 1.0);
    REQUIRE(img.pixel(10, 10) == mpirl::colors::white);
    REQUIRE(img.pixel(15, 10) == mpirl::colors::blue);
    REQUIRE(img.pixel(10, 5) == mpirl::colors::blue);
    REQUIRE(img.pixel(17, 10) == mpirl::colors::white);
}

TEST_CASE("Image: lines are connected, end where asked and honour width", "[core][image]") {
    Image img(40, 30, mpirl::colors::white);
    img.line(0.5, 0.5, 30.5, 10.5, mpirl::colors::black);  // shallow: one pixel a column
    for (int x = 0; x <= 30; ++x) {
        int in_column = 0;
        for (int y = 0; y < 30; ++y) in_column += img.pixel(x, y) == mpirl::colors::black ? 1 : 0;
        REQUIRE(in_column >= 1);
        REQUIRE(in_column <= 2);
    }
    REQUIRE(img.pixel(0, 0) == mpirl::colors::black);
    REQUIRE(img.pixel(30, 10) == mpirl::colors::black);
    for (int y = 0; y < 30; ++y) REQUIRE(img.pixel(32, y) == mpirl::colors::white);

    img.fill({255, 255, 255});
    img.line(5.5, 15.5, 25.5, 15.5, mpirl::colors::black, 3.0);  // horizontal, 3 px thick
    REQUIRE(img.pixel(15, 14) == mpirl::colors::black);
    REQUIRE(img.pixel(15, 15) == mpirl::colors::black);
    REQUIRE(img.pixel(15, 16) == mpirl::colors::black);
    REQUIRE(img.pixel(15, 13) == mpirl::colors::white);
    REQUIRE(img.pixel(15, 17) == mpirl::colors::white);

    img.fill({255, 255, 255});
    img.polyline({0.5, 10.5, 10.5}, {0.5, 0.5, 10.5}, mpirl::colors::red);
    REQUIRE(img.pixel(5, 0) == mpirl::colors::red);
    REQUIRE(img.pixel(10, 5) == mpirl::colors::red);
    REQUIRE(img.pixel(5, 5) == mpirl::colors::white);
    REQUIRE_THROWS_AS(img.polyline({0, 1}, {0}, mpirl::colors::red), mpirl::InvalidArgument);
}

TEST_CASE("Image: alpha blends over the existing colour", "[core][image]") {
    Image img(2, 1, Rgb{0, 100, 200});
    img.set(0, 0, Rgb{200, 100, 0}, 0.5);
    REQUIRE(img.pixel(0, 0) == Rgb{100, 100, 100});
    img.set(1, 0, Rgb{255, 255, 255}, 0.0);
    REQUIRE(img.pixel(1, 0) == Rgb{0, 100, 200});
}

TEST_CASE("Colormap: ends, monotone lightness and clamping", "[core][image]") {
    using mpirl::Colormap;
    using mpirl::colormap;
    REQUIRE(colormap(0.0, Colormap::Gray) == Rgb{0, 0, 0});
    REQUIRE(colormap(1.0, Colormap::Gray) == Rgb{255, 255, 255});
    REQUIRE(colormap(-3.0) == colormap(0.0));
    REQUIRE(colormap(7.0) == colormap(1.0));
    REQUIRE(colormap(std::numeric_limits<double>::quiet_NaN()) == colormap(0.0));
    // A perceptual map must get lighter as the value grows (Rec. 709 luma).
    double previous = -1.0;
    for (int k = 0; k <= 100; ++k) {
        const Rgb c = colormap(k / 100.0, Colormap::Viridis);
        const double luma = 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b;
        REQUIRE(luma > previous);
        previous = luma;
    }
    // The diverging map is lightest in the middle.
    const auto luma = [](Rgb c) { return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b; };
    REQUIRE(luma(colormap(0.5, Colormap::Diverging)) > luma(colormap(0.1, Colormap::Diverging)));
    REQUIRE(luma(colormap(0.5, Colormap::Diverging)) > luma(colormap(0.9, Colormap::Diverging)));
}

TEST_CASE("Heat map: entries map to bands, range from finite values, NaN masked", "[core][image]") {
    mpirl::Matrix<double> f(2, 3);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    f << 0.0, 1.0, 2.0,  //
        4.0, nan, 3.0;
    mpirl::HeatmapOptions opt;
    opt.map = mpirl::Colormap::Gray;
    opt.nan_color = mpirl::colors::red;
    const Image img = mpirl::heatmap_image(f, 4, opt);
    REQUIRE(img.width() == 12);
    REQUIRE(img.height() == 8);
    REQUIRE(img.pixel(0, 0) == Rgb{0, 0, 0});           // 0 = min
    REQUIRE(img.pixel(3, 3) == Rgb{0, 0, 0});
    REQUIRE(img.pixel(4, 0) == mpirl::colormap(0.25, mpirl::Colormap::Gray));
    REQUIRE(img.pixel(0, 4) == Rgb{255, 255, 255});     // 4 = max
    REQUIRE(img.pixel(5, 5) == mpirl::colors::red);     // NaN entry
    REQUIRE(img.pixel(11, 7) == mpirl::colormap(0.75, mpirl::Colormap::Gray));
    REQUIRE(count(img, mpirl::colors::red) == 16);

    const auto range = mpirl::heatmap_range(f);
    REQUIRE(range[0] == 0.0);
    REQUIRE(range[1] == 4.0);
    opt.lo = -4.0;
    opt.hi = 4.0;
    const Image fixed = mpirl::heatmap_image(f, 1, opt);
    REQUIRE(fixed.pixel(0, 0) == mpirl::colormap(0.5, mpirl::Colormap::Gray));

    mpirl::Matrix<double> constant = mpirl::Matrix<double>::Constant(2, 2, 3.0);
    REQUIRE(mpirl::heatmap_image(constant, 1).pixel(1, 1) == mpirl::colormap(0.5));
    REQUIRE_THROWS_AS(mpirl::heatmap_image(mpirl::Matrix<double>(0, 3), 1), mpirl::InvalidArgument);
    REQUIRE_THROWS_AS(mpirl::heatmap_image(f, 0), mpirl::InvalidArgument);
}

TEST_CASE("write_png: a valid PNG of the right size that decodes to the same pixels", "[core][image]") {
    Image img(37, 23, mpirl::colors::white);
    img.fill_rect(3, 4, 20, 15, mpirl::colors::purple);
    img.fill_circle(30, 10, 5, mpirl::colors::orange);
    img.line(0, 22, 36, 0, mpirl::colors::black, 2.0);
    const auto path = temp_file("primitives.png");
    std::filesystem::remove(path);
    mpirl::write_png(path, img);
    REQUIRE(std::filesystem::exists(path));
    REQUIRE_FALSE(std::filesystem::exists(path.string() + ".tmp"));

    const auto bytes = read_bytes(path);
    REQUIRE(bytes.size() > 33);
    const unsigned char signature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    for (int i = 0; i < 8; ++i) REQUIRE(bytes[static_cast<std::size_t>(i)] == signature[i]);
    REQUIRE(std::string(bytes.begin() + 12, bytes.begin() + 16) == "IHDR");
    REQUIRE(be32(bytes, 16) == 37u);
    REQUIRE(be32(bytes, 20) == 23u);

    int w = 0, h = 0, channels = 0;
    unsigned char* decoded = stbi_load_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &channels, 3);
    REQUIRE(decoded != nullptr);
    REQUIRE(w == 37);
    REQUIRE(h == 23);
    bool same = true;
    for (int i = 0; i < 37 * 23 * 3; ++i) same = same && decoded[i] == img.data()[i];
    stbi_image_free(decoded);
    REQUIRE(same);

    // Overwriting an existing file works and replaces it.
    Image small(2, 2, mpirl::colors::black);
    mpirl::write_png(path, small);
    REQUIRE(be32(read_bytes(path), 16) == 2u);
}

TEST_CASE("write_png: IoError naming the path when the folder is missing", "[core][image]") {
    Image img(4, 4);
    const auto bad = temp_file("no_such_folder") / "deeper" / "x.png";
    REQUIRE_THROWS_AS(mpirl::write_png(bad, img), mpirl::IoError);
    REQUIRE_THROWS_WITH(mpirl::write_png(bad, img), Catch::Contains("deeper"));
    // A path that names an existing folder cannot be replaced by a file.
    const auto dir = temp_file("a_folder");
    std::filesystem::create_directories(dir / "inside");
    REQUIRE_THROWS_AS(mpirl::write_png(dir, img), mpirl::IoError);
    REQUIRE_FALSE(std::filesystem::exists(dir.string() + ".tmp"));
}
