// The pneumri C API from C++17: handles owned by std::unique_ptr, a hardware-interface
// shaped class (read the sensors, compute, write the valve), and the error codes. Built
// and run by the test suite (crates/pneu_ffi/tests/c_closed_loop.rs):
//
//   c++ -std=c++17 -O2 -Wall -Wextra -Icrates/pneu_ffi/include examples/c/embed.cpp
//       target/release/libpneu_ffi.a -lpthread -ldl -lm -o embed
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>

#include "pneumri.h"

namespace {

struct ConfigDeleter {
    void operator()(PneuConfig *c) const { pneu_config_free(c); }
};
struct ControllerDeleter {
    void operator()(PneuController *k) const { pneu_controller_free(k); }
};
struct PlantDeleter {
    void operator()(PneuPlant *p) const { pneu_plant_free(p); }
};
using Config = std::unique_ptr<PneuConfig, ConfigDeleter>;
using Controller = std::unique_ptr<PneuController, ControllerDeleter>;
using Plant = std::unique_ptr<PneuPlant, PlantDeleter>;

void check(int rc, const char *what) {
    if (rc != PNEU_OK) {
        throw std::runtime_error(std::string(what) + ": " + pneu_last_error());
    }
}

// One axis as a ros2_control-style hardware interface would hold it: the controller
// runs inside write(), between the sensor read and the valve command.
class Axis {
  public:
    explicit Axis(double dt) {
        Config cfg(pneu_config_new());
        check(pneu_config_preset(cfg.get(), "default"), "preset");
        check(pneu_config_set(cfg.get(), "L_l", 10.0), "L_l");
        ctrl_.reset(pneu_controller_new(cfg.get(), dt));
        plant_.reset(pneu_plant_new(cfg.get(), nullptr, dt)); // at rest at x = 0
        if (!ctrl_ || !plant_) throw std::runtime_error(pneu_last_error());
        double state[4];
        check(pneu_plant_state(plant_.get(), state), "state");
        x_ = state[0];
        p_v_ = state[3];
    }
    // Sensors (here the simulated plant's readings of the last period).
    void read(double &x, double &p_v) const {
        x = x_;
        p_v = p_v_;
    }
    // Controller step, then the valve: one period of the plant.
    double write(double x_d, double dx_d, double ddx_d) {
        double u = 5.0;
        check(pneu_controller_step(ctrl_.get(), x_, p_v_, x_d, dx_d, ddx_d, &u), "step");
        check(pneu_plant_step(plant_.get(), u, &x_, &p_v_), "plant");
        return u;
    }
    uint32_t fault() const { return pneu_controller_fault(ctrl_.get()); }

  private:
    Controller ctrl_;
    Plant plant_;
    double x_ = 0.0, p_v_ = 0.0;
};

int fails(const char *what) {
    std::fprintf(stderr, "embed: %s\n", what);
    return 1;
}

} // namespace

int main() {
    try {
        Axis axis(1e-3);
        double x = 0.0, p_v = 0.0;
        for (int k = 0; k < 2000; k++) {
            axis.read(x, p_v);
            double t = k * 1e-3;
            axis.write(0.01 * std::sin(t), 0.01 * std::cos(t), -0.01 * std::sin(t));
            if (axis.fault() != 0) return fails("unexpected fault");
        }
        axis.read(x, p_v);
        if (!(std::fabs(x - 0.01 * std::sin(2.0)) < 2e-3)) return fails("does not track");
    } catch (const std::exception &e) {
        return fails(e.what());
    }
    // Refusals: NULL handles, unknown names, bad values, a short checkpoint buffer.
    double u = 0.0;
    if (pneu_controller_step(nullptr, 0, 3e5, 0, 0, 0, &u) != PNEU_ERR_NULL) return fails("null");
    if (pneu_controller_fault(nullptr) != PNEU_FAULT_INVALID_HANDLE) return fails("fault");
    Config cfg(pneu_config_new());
    if (pneu_config_set(cfg.get(), "A_c", 1.0) != PNEU_ERR_FIELD) return fails("field");
    if (std::strstr(pneu_last_error(), "A_a") == nullptr) return fails("message");
    if (pneu_config_set(cfg.get(), "m", -1.0) != PNEU_ERR_RANGE) return fails("range");
    if (pneu_config_preset(cfg.get(), "nope") != PNEU_ERR_FIELD) return fails("preset");
    if (pneu_controller_new(cfg.get(), 1.0) != nullptr) return fails("dt");
    if (pneu_last_error_code() != PNEU_ERR_RANGE) return fails("dt code");
    Controller k(pneu_controller_new(cfg.get(), 1e-3));
    uint8_t small[16];
    if (pneu_controller_save(k.get(), small, sizeof small) != PNEU_ERR_ARGUMENT)
        return fails("short buffer");
    std::puts("embed: ok");
    return 0;
}
