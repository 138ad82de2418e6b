// mcdem/simulation.hpp — the simulation: state, contact model, walls, box, and the step.
//
// One velocity-Verlet step (Simulation::step) runs these stages, each a parallel loop that
// writes only its own indices (no atomics; bit-identical for any thread count):
//   1. kick    v += dt/2 F/m,  omega += dt/2 T/I                      (per particle)
//   2. drift   x += dt v; walls move; Lees–Edwards offset advances; wrap into the box
//      (1 and 2 are one fused pass, which also does the list's displacement bookkeeping)
//   3. refresh neighbour list if the skin may be exceeded (history carried by (i, j) key)
//   4. geometry + multi-contact aggregation (only when a multi-contact model is on)
//   5. pair forces                                                     (per pair)
//   6. gather  F_k = m_k g + sum over incident pairs in fixed CSR order + wall contacts
//   7. kick    v += dt/2 F/m,  omega += dt/2 T/I
//   8. guards  non-finite state (checked in the pass of 7), overlap past the threshold
//      -> SimulationError
// The force evaluation of a fresh (or restored-without-forces) state does not advance the
// tangential history (as LAMMPS `setup`).
#pragma once

#include "mcdem/box.hpp"
#include "mcdem/contact/model.hpp"
#include "mcdem/materials.hpp"
#include "mcdem/multicontact.hpp"
#include "mcdem/neighbor.hpp"
#include "mcdem/particles.hpp"
#include "mcdem/timers.hpp"

#include <cstdint>
#include <vector>

namespace mcdem {

struct RestartState;  // checkpoint.hpp

// Largest values seen in the last force evaluation (for guards and warnings).
struct Diagnostics {
    double max_overlap_ratio = 0.0;  // max delta / min(r_i, r_j) over contacts [-]
    Index overlap_a = -1, overlap_b = -1;  // the pair (b = -(wall+1) for a wall)
    double max_omega_dt = 0.0;       // max dt * sqrt(S_n / m*) over contacts [-]
    Index stiff_a = -1, stiff_b = -1;
    double max_mc_ratio = 0.0;       // max |multi-contact correction| / r over contact sides
    Index mc_particle = -1;
    std::int64_t n_switched = 0;     // contact sides that fell back to pairwise (MPR switch)
    double implicit_residual = 0.0;  // last fixed-point residual (implicit MC)
    int implicit_iterations = 0;
    int threads = 1;                 // OpenMP team of the per-particle gather (1: it ran serially,
                                     //   below parallel::kParallelMin particles or 1 thread)
};

class Simulation {
public:
    Simulation(const Box& box, const ContactModelParams& model, const MultiContactParams& mc,
               double dt);

    // ---- set-up -------------------------------------------------------------------------
    int add_material(const Material& m);
    // Append n particles. x, r: required; v, omega, density: may be null (zero velocity,
    // material density); ids may be null (0..N-1 continuing).
    void add_particles(Index n, const double* x, const double* r, const double* v,
                       const double* omega, const double* density, int material,
                       const std::int64_t* ids);
    int add_wall(const Vec3& point, const Vec3& normal, const Vec3& velocity, int material);
    void set_wall_velocity(int w, const Vec3& v);
    void set_wall_point(int w, const Vec3& p);
    void set_gravity(const Vec3& g) { gravity_ = g; }
    void set_dt(double dt);
    void set_skin(double skin);
    void set_box(const Box& b);              // invalidates the neighbour list
    void set_model(const ContactModelParams& m, const MultiContactParams& mc);
    void set_radii(const double* r);         // radius growth; masses follow the material
    void set_masses(const double* m);        // exact masses (checkpoint restore)
    // Viscous background drag F = -m eta v, T = -I eta omega (packing preparation) [1/s].
    void set_background_damping(double eta);
    double background_damping() const { return drag_; }
    void mark_moved();                       // positions were edited from outside
    void set_max_overlap_ratio(double r) { max_overlap_ratio_ = r; }
    void set_time(double t, std::int64_t step) { time_ = t; step_ = step; }

    // ---- running ------------------------------------------------------------------------
    void run(std::int64_t n_steps);
    void step();
    // Force evaluation at the current state without advancing history (used at start-up and
    // by observers); run() calls it itself when needed.
    void evaluate_forces() { evaluate(false); forces_valid_ = true; }
    void invalidate_forces() { forces_valid_ = false; }

    // ---- access -------------------------------------------------------------------------
    Particles& particles() { return p_; }
    const Particles& particles() const { return p_; }
    const std::vector<Wall>& walls() const { return walls_; }
    const std::vector<Material>& materials() const { return materials_; }
    const Box& box() const { return box_; }
    const ContactModelParams& model() const { return model_; }
    const MultiContactParams& multicontact() const { return mc_; }
    const NeighborList& neighbors() const { return nl_; }
    const Diagnostics& diagnostics() const { return diag_; }
    // Stage timers (timers.hpp): off by default; turning them on (or off) resets them.
    void set_stage_timing(bool on) { timers_.reset(); timers_.enabled = on; }
    const StageTimers& stage_timers() const { return timers_; }
    double dt() const { return dt_; }
    double time() const { return time_; }
    std::int64_t step_count() const { return step_; }
    Vec3 gravity() const { return gravity_; }
    double skin() const { return nl_.skin; }
    double zeta() const { return zeta_; }
    double max_overlap_ratio() const { return max_overlap_ratio_; }
    bool forces_valid() const { return forces_valid_; }

    // per-pair results of the last evaluation (indices of the neighbour list)
    const std::vector<double>& pair_force() const { return pair_force_; }      // (P x 3) [N]
    const std::vector<double>& pair_fn() const { return pair_fn_; }            // (P) [N]
    const std::vector<double>& pair_history() const { return pair_history_; }  // (P x 3) [m]
    const std::vector<double>& pair_correction() const { return pair_corr_; }  // (P x 2) [m]
    // per (particle, wall) results, index k * n_walls + w
    const std::vector<double>& wall_contact_force() const { return wall_force_; }  // (N*W x 3)
    const std::vector<double>& wall_history() const { return wall_history_; }      // (N*W x 3)
    const std::vector<double>& wall_fn() const { return wall_fn_; }                // (N*W)
    const std::vector<double>& wall_correction() const { return wall_corr_; }      // (N*W)

    // Force of the particles on each wall, summed deterministically: (W x 3) [N].
    std::vector<double> wall_forces() const;

    // Rebuild the neighbour list now, carrying the persistent per-pair fields.
    void rebuild_neighbors();

    // Pair geometry of the current state (minimum image): d = x_i - x_j, overlap, unit n.
    struct PairGeom {
        Vec3 d, dv, n;
        double dist, delta;
    };
    PairGeom pair_geometry(Index q) const;

    PairMaterial pair_material(Index a, Index b) const {
        return pair_mat_[p_.material[a] * materials_.size() + p_.material[b]];
    }
    PairMaterial wall_material(Index a, int w) const {
        return wall_mat_[p_.material[a] * walls_.size() + w];
    }

    // checkpoint.hpp: the state beyond particles and walls, captured and restored (validated)
    friend RestartState capture_restart(const Simulation& sim);
    friend void restore_restart(Simulation& sim, const RestartState& state);

private:
    void evaluate(bool update_history);
    std::vector<PairField> pair_fields();
    template <class Law>
    void multicontact_stage(const Law& law);
    // One aggregation pass: corrections from source forces fn_pair (P), fn_wall (N*W).
    // pass (multicontact.hpp): direct, or build / apply the per-step kernel cache (implicit).
    void mc_aggregate(const double* fn_pair, const double* fn_wall, MCPass pass = MCPass::direct);
    template <class Law>
    double mc_normal_forces(const Law& law, double* fn_pair, double* fn_wall, Index& worst) const;
    template <class Law, bool Friction, bool MC>
    void pair_stage(const Law& law, bool update_history);
    template <class Law, bool Friction, bool MC>
    void gather_stage(const Law& law, bool update_history);
    void kick_drift();
    Index kick_check();
    void refresh_tables();
    void resize_pair_arrays();
    void check_guards(Index first_non_finite);

    Particles p_;
    Box box_;
    ContactModelParams model_;
    MultiContactParams mc_;
    std::vector<Material> materials_;
    std::vector<Wall> walls_;
    NeighborList nl_;
    Diagnostics diag_;
    StageTimers timers_;
    Vec3 gravity_ = Vec3::Zero();
    double dt_ = 0.0;
    double time_ = 0.0;
    std::int64_t step_ = 0;
    double zeta_ = 0.0;
    double max_overlap_ratio_ = 0.5;
    double drag_ = 0.0;
    bool forces_valid_ = false;

    std::vector<PairMaterial> pair_mat_;  // (M x M)
    std::vector<PairMaterial> wall_mat_;  // (M x W)

    // per pair (neighbour-list index)
    std::vector<double> pair_force_;    // (P x 3) force on i [N]
    std::vector<double> pair_torque_;   // (P x 6) torque on i, on j [N m]  (friction only)
    std::vector<double> pair_fn_;       // (P) normal force of the last evaluation [N]
    std::vector<double> pair_history_;  // (P x 3) tangential spring [m]     (friction only)
    std::vector<double> pair_corr_;     // (P x 2) MC correction of the i and j sides [m]
    McPairGeometry mc_geo_;             // geometry of the MC stage (MC only)
    // per (particle, wall)
    std::vector<double> wall_force_;    // (N*W x 3) force of wall w on particle k [N]
    std::vector<double> wall_fn_;       // (N*W) [N]
    std::vector<double> wall_history_;  // (N*W x 3) [m]                        (friction only)
    std::vector<double> wall_corr_;     // (N*W) MC correction [m]
    std::vector<double> mc_scratch_;    // implicit MC: iterate forces (P + N*W) [N]
    // implicit MC kernel cache of one step (multicontact.cpp): per particle with >= 2 real
    // contacts, its contacts (force index, correction slot, overlap > 0) and kernel matrix
    std::vector<std::int64_t> mc_row_, mc_kofs_;  // (N + 1) offsets into the two below
    std::vector<std::int64_t> mc_inc_f_;          // q < P: pair, P + k*W + w: wall
    std::vector<double*> mc_inc_slot_;
    std::vector<char> mc_inc_pos_;
    std::vector<double> mc_k_;                    // row c of particle k: K(s -> c) [m/N]
    MCKernelCache mc_kcache_;                     // explicit mode, across steps (kernel_refresh)

};

}  // namespace mcdem
