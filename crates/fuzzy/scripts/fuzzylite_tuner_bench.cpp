// The 45-rule tuner (exported to FLL by `cargo xtask fuzzy export`) in
// fuzzylite's C++ engine: minimum over batches of 1000 evaluations of the
// same 4096 varied inputs as the Rust benches (xorshift, seed
// 0x123456789abcdef0). Written for this project against fuzzylite's public
// API; built by fuzzylite_side_by_side.sh, outside the repository.
// Usage: bench TUNER.fll [BATCHES]; exits 1 if an output sum is not finite.
#include "fuzzylite/Headers.h"
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <vector>
int main(int argc, char** argv) {
    std::ifstream f(argv[1]);
    std::stringstream ss; ss << f.rdbuf();
    fl::Engine* e = fl::FllImporter().fromString(ss.str());
    uint64_t s = 0x123456789abcdef0ULL;
    auto next = [&]() { s ^= s << 13; s ^= s >> 7; s ^= s << 17; return (double)(s >> 11) / (double)(1ULL << 53); };
    std::vector<double> xs;
    for (int i = 0; i < 4096; ++i) { double a = next() * 2.4 - 1.2, b = next() * 2.4 - 1.2, c = next() * 1.2 - 0.1; xs.push_back(a); xs.push_back(b); xs.push_back(c); }
    fl::InputVariable* in[3] = {e->getInputVariable(0), e->getInputVariable(1), e->getInputVariable(2)};
    fl::OutputVariable* out = e->getOutputVariable(0);
    double sum = 0, best = 1e300;
    int batches = argc > 2 ? atoi(argv[2]) : 300;
    for (int b = 0; b < batches; ++b) {
        auto t = std::chrono::steady_clock::now();
        for (int k = 0; k < 1000; ++k) {
            const double* x = &xs[3 * ((b * 1000 + k) & 4095)];
            in[0]->setValue(x[0]); in[1]->setValue(x[1]); in[2]->setValue(x[2]);
            e->process();
            sum += out->getValue();
        }
        double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t).count() / 1000.0;
        if (ns < best) best = ns;
    }
    // The sum over one pass of the 4096 inputs, to compare with the Rust driver.
    double check = 0;
    for (int k = 0; k < 4096; ++k) { in[0]->setValue(xs[3*k]); in[1]->setValue(xs[3*k+1]); in[2]->setValue(xs[3*k+2]); e->process(); check += out->getValue(); }
    printf("fuzzylite C++: %.1f ns per evaluation (min of %d batches of 1000); sum over the 4096 inputs %.12f\n", best, batches, check);
    return std::isfinite(sum) && std::isfinite(check) ? 0 : 1;
}
