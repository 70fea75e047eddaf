// A fixed-rate C++ control loop around a controller exported by nspi_sym.
//
//   nspi export single-agent --controller pd --out out/c && make -C out/c
//   g++ -std=c++17 -O2 -I out/c examples/export_control_loop.cpp out/c/libnspi_controller.a -lm -o loop
//   ./loop            # real time: one step every Δt
//   ./loop --fast     # as fast as possible
//
// The robot is simulated here by the controller's design model (nspi_model_step); on a robot,
// read_state() and apply() talk to the hardware. nspi_controller_step allocates nothing, so the
// loop body is real-time safe; everything is allocated before the loop.
#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "nspi_controller.h"

class Controller {
  public:
    using State = std::array<double, NSPI_NX>;
    using Input = std::array<double, NSPI_NU>;

    explicit Controller(const nspi_options &opt) : c_(nspi_controller_new(&opt), nspi_controller_free) {
        if (!c_) throw std::runtime_error("nspi_controller_new: bad options or out of memory");
    }
    void set(const char *name, const double *value, int n) { check(nspi_controller_set_param(c_.get(), name, value, n)); }
    Input step(double t, const State &x) {
        Input u;
        check(nspi_controller_step(c_.get(), t, x.data(), u.data()));
        return u;
    }
    State model_step(const State &x, const Input &u, double dt) const {
        State next;
        check(nspi_model_step(c_.get(), x.data(), u.data(), dt, next.data()));
        return next;
    }
    nspi_stats stats() const {
        nspi_stats st;
        nspi_controller_stats(c_.get(), &st);
        return st;
    }

  private:
    static void check(int status) {
        if (status != NSPI_OK) throw std::runtime_error(std::string("nspi: ") + nspi_status_string(status));
    }
    std::unique_ptr<nspi_controller, void (*)(nspi_controller *)> c_;
};

int main(int argc, char **argv) {
    const bool fast = argc > 1 && std::strcmp(argv[1], "--fast") == 0;
    nspi_options opt;
    nspi_options_default(&opt);
    Controller ctrl(opt);
    Controller::State x;
    std::memcpy(x.data(), nspi_x0, sizeof(double) * NSPI_NX);
    const auto period = std::chrono::duration<double>(opt.dt);
    auto next = std::chrono::steady_clock::now();
    double worst_ms = 0.0;
    for (long i = 0; i < NSPI_N_STEPS; ++i) {
        const double t = opt.t0 + i * opt.dt;
        const Controller::Input u = ctrl.step(t, x);  // x = read_state() on a robot
        worst_ms = std::max(worst_ms, ctrl.stats().step_ms);
        x = ctrl.model_step(x, u, opt.dt);  // apply(u) on a robot
        if (!fast) {
            next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
            std::this_thread::sleep_until(next);
        }
    }
    std::printf("t = %g s: x =", opt.t0 + NSPI_N_STEPS * opt.dt);
    for (double xi : x) std::printf(" %.6g", xi);
    std::printf("; slowest step %.3f ms\n", worst_ms);
    return 0;
}
