// Two scenes that set every scene key of docs/scene.md to a value other than its default (a hopper
// with every optional table, and a grains scene with grains and walls), for the tests of the
// canonical scene text (tests/sim/scene_toml_test.cpp) and of the sweep's case key
// (tests/sweep/sweep_plan_test.cpp). A new scene key belongs in one of them.
#pragma once

namespace hopper::test {

inline constexpr char kEveryKeyHopperScene[] = R"([scene]
name = "every_key"
kind = "hopper"
[geometry]
outlet_mm = 12.5
baffle_length_mm = 7.25
height_mm = 125.1
baffle_height_mm = 21.0
fill_height_mm = 80.0
[grains]
diameter_mm = 1.9
size_spread = 0.1
density_kg_m3 = 2500.0
youngs_modulus_Pa = 2.0e8
poisson_ratio = 0.25
[contact]
friction = 0.4
wall_friction = 0.3
restitution = 0.8
plate_friction = 0.05
plate_spring_period_steps = 40.0
[gravity]
inclination_deg = 20.0
[time]
step_s = "auto"
auto_steps_per_contact = 60.0
impact_speed_m_s = 1.5
duration_s = 0.7
warmup_min_s = 0.15
sample_interval_s = 0.004
trajectory_interval_s = 0.02
[run]
seed = 42
threads = 1
checkpoint_interval_s = 30.0
[neighbour]
skin_d = 0.3
[fill]
method = "pour"
pour_speed_m_s = 0.8
pour_band_d = 20.0
pour_fraction = 0.3
lattice_gap = 0.06
jitter = 0.01
packing_fraction = 0.8
settle_max_s = 0.4
settle_speed_m_s = 0.02
grains = 300
[reinject]
mode = "pile_surface"
below_mm = 2.0
speed_m_s = 0.07
interval_s = 0.002
[fields]
interval_s = 0.02
start_s = 0.1
cell_mm = 2.5
kernel = "gauss"
width_mm = 3.5
block_snapshots = 5
contacts = false
outlet_band_mm = 2.5
outlet_cell_mm = 0.6
outlet_width_mm = 2.2
transition_cell_mm = 6.0
transition_fraction = 0.07
[order]
interval_s = 0.02
neighbour_factor = 1.3
ordered_above = 0.7
[clogging]
no_flow_s = 0.5
stop_on_clog = false
)";

inline constexpr char kEveryKeyGrainsScene[] = R"([scene]
name = "every_key_grains"
kind = "grains"
[grains]
diameter_mm = 1.8
size_spread = 0.05
density_kg_m3 = 2600.0
youngs_modulus_Pa = 5.0e7
poisson_ratio = 0.2
[contact]
friction = 0.3
wall_friction = 0.2
restitution = 0.7
plate_friction = 0.1
plate_spring_period_steps = 30.0
[gravity]
gravity_m_s2 = 3.0
[time]
step_s = 2e-7
auto_steps_per_contact = 70.0
impact_speed_m_s = 0.5
duration_s = 0.003
warmup_min_s = 0.001
sample_interval_s = 0.0005
trajectory_interval_s = 0.001
[run]
seed = 5
threads = 2
checkpoint_interval_s = 10.0
[neighbour]
skin_d = 0.4
[[grain]]
x_mm = 0.3
y_mm = 0.1
vx_m_s = 0.5
vy_m_s = -0.2
omega_rad_s = 1.5
diameter_mm = 2.0
[[grain]]
x_mm = 2.4
y_mm = 0.7
vx_m_s = -0.1
vy_m_s = 0.05
omega_rad_s = -3.0
diameter_mm = 1.7
[[wall]]
from_mm = [-5.0, -3.0]
to_mm = [5.0, -2.5]
)";

}  // namespace hopper::test
