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
#include "mcdem/energy.hpp"
#include "mcdem/materials.hpp"
#include "mcdem/multicontact.hpp"
#include "mcdem/neighbor.hpp"
#include "mcdem/parallel.hpp"
#include "mcdem/particles.hpp"
#include "mcdem/timers.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace mcdem {

struct RestartState;  // checkpoint.hpp

// Largest values seen in the last force evaluation (for guards and warnings).
struct Diagnostics {
    double max_overlap_ratio = 0.0;        // max delta / min(r_i, r_j) over contacts [-]
    Index overlap_a = -1, overlap_b = -1;  // the pair (b = -(wall+1) for a wall)
    double max_omega_dt = 0.0;             // max dt * sqrt(S_n / m*) over contacts [-]
    Index stiff_a = -1, stiff_b = -1;
    double max_mc_ratio = 0.0;  // max |multi-contact correction| / r over contact sides
    Index mc_particle = -1;
    std::int64_t n_switched = 0;     // contact sides that fell back to pairwise (MPR switch)
    double implicit_residual = 0.0;  // last fixed-point residual (implicit MC)
    int implicit_iterations = 0;
    double implicit_relaxation = 1.0;  // relaxation the last step ended with (implicit MC)
    int threads = 1;  // OpenMP team of the per-particle gather (1: it ran serially,
                      //   below parallel::kParallelMin particles or 1 thread)
};

// What a run does with a particle that leaves the box through a face of an open (non-
// periodic) axis, i.e. whose centre lies farther than its own radius outside the box there:
// stop with SimulationError(kind "lost") naming the particles (default, like LAMMPS' "Lost
// atoms"), or remove it at the step it left (an open boundary; logged in lost_ids/lost_steps).
enum class LostPolicy { error, remove };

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
    void set_box(const Box& b);  // invalidates the neighbour list
    void set_model(const ContactModelParams& m, const MultiContactParams& mc);
    // The patch-averaged finite-sphere kernel of material k (MCKernel::sphere_patch; it
    // depends on the material's nu, so the Python layer builds it: mcdem/engine/patch_kernel.py).
    void set_patch_kernel(int material, const PatchKernelTable& table);
    void set_radii(const double* r);   // radius growth; masses follow the material
    void set_masses(const double* m);  // exact masses (checkpoint restore)
    // Viscous background drag F = -m eta v, T = -I eta omega (packing preparation) [1/s].
    void set_background_damping(double eta);
    double background_damping() const { return drag_; }
    void mark_moved();  // positions were edited from outside
    void set_max_overlap_ratio(double r) { max_overlap_ratio_ = r; }
    void set_lost_policy(LostPolicy p) { lost_policy_ = p; }
    LostPolicy lost_policy() const { return lost_policy_; }
    // Remove particles (user indices, each in [0, N)): the others keep their order (user
    // indices above a removed one shift down), ids, state and contact history; the removed
    // ids are logged with the current step in lost_ids / lost_steps.
    void remove_particles(const std::vector<Index>& user_indices);
    void set_time(double t, std::int64_t step) {
        time_ = t;
        step_ = step;
    }

    // ---- running ------------------------------------------------------------------------
    // Both read the user-order state (the views may have changed velocities) into the working
    // copy first and write it back at the end, also when they throw.
    void run(std::int64_t n_steps);
    // Force evaluation at the current state without advancing history (used at start-up and
    // by observers); run() calls it itself when needed.
    void evaluate_forces();
    void invalidate_forces() { forces_valid_ = false; }
    // Energy ledger (energy.hpp): on starts a fresh one at the current state (evaluating the
    // forces first when they are stale), off drops it. While on, every step adds its works
    // (one extra pass over the contacts and particles; off: no cost).
    void set_energy_tracking(bool on);
    const EnergyLedger& energy_ledger() const { return ledger_; }

    // ---- particle order -----------------------------------------------------------------
    // On (default): at every neighbour rebuild the working copy is re-sorted along a Morton
    // curve of the neighbour cells (spatial_order), so that neighbours in space are
    // neighbours in memory. Off: the engine works in the user's order (after the next
    // rebuild), with results bit-identical to an engine that never sorts.
    void set_spatial_sort(bool on);
    bool spatial_sort() const { return spatial_sort_; }

    // ---- access -------------------------------------------------------------------------
    // The particles in the user's order (index k = the k-th particle added): the state the
    // API shows (zero-copy views), current between calls of run / evaluate_forces.
    Particles& particles() { return p_; }
    const Particles& particles() const { return p_; }
    // The working copy the stages use, in internal order: particle k of the neighbour list,
    // of the per-pair arrays and of the per-(particle, wall) rows is working_particles()[k],
    // the user's particle to_user(k). It is particles() itself while the order is the user's.
    const Particles& working_particles() const { return work(); }
    Index to_user(Index k) const { return sorted_ ? order_[k] : k; }
    Index to_internal(Index u) const { return sorted_ ? rank_[u] : u; }
    // internal -> user index (N), empty while the order is the user's
    const std::vector<Index>& order() const { return order_; }
    std::int64_t n_reorders() const { return n_reorders_; }
    const std::vector<Wall>& walls() const { return walls_; }
    const std::vector<Material>& materials() const { return materials_; }
    const Box& box() const { return box_; }
    const ContactModelParams& model() const { return model_; }
    const MultiContactParams& multicontact() const { return mc_.params(); }
    const MultiContactStage& multicontact_stage() const { return mc_; }
    const NeighborList& neighbors() const { return nl_; }
    Diagnostics diagnostics() const;  // particle indices are user indices
    // Stage timers (timers.hpp): off by default; turning them on (or off) resets them.
    void set_stage_timing(bool on) {
        timers_.reset();
        timers_.enabled = on;
    }
    const StageTimers& stage_timers() const { return timers_; }
    double dt() const { return dt_; }
    double time() const { return time_; }
    std::int64_t step_count() const { return step_; }
    Vec3 gravity() const { return gravity_; }
    double skin() const { return nl_.skin; }
    double zeta() const { return zeta_; }
    double max_overlap_ratio() const { return max_overlap_ratio_; }
    bool forces_valid() const { return forces_valid_; }
    // particles removed so far (remove_particles, or lost under LostPolicy::remove): their
    // ids and the step each was removed at, in removal order
    const std::vector<std::int64_t>& lost_ids() const { return lost_ids_; }
    const std::vector<std::int64_t>& lost_steps() const { return lost_steps_; }

    // per-pair results of the last evaluation (pair indices of the neighbour list, whose
    // particle indices are internal)
    const std::vector<double>& pair_force() const { return pair_force_; }      // (P x 3) [N]
    const std::vector<double>& pair_history() const { return pair_history_; }  // (P x 3) [m]
    const std::vector<double>& pair_fn() const { return pair_fn_; }            // (P) [N]
    // multi-contact only (empty otherwise): correction of the i and j sides (P x 2) [m]
    const std::vector<double>& pair_correction() const { return mc_.pair_corr(); }
    // the conservative closure's three-body forces per side (2P x 3) and energy beyond the
    // normal law's (MultiContactStage::conjugate, closure_energy); empty / 0 unless on
    bool mc_conservative() const { return mc_.conservative(); }
    const std::vector<double>& mc_conjugate() const { return mc_.conjugate(); }
    double mc_closure_energy() const { return mc_.closure_energy(); }
    // per (particle, wall) results, index k * n_walls + w (k internal)
    const std::vector<double>& wall_contact_force() const { return wall_force_; }   // (N*W x 3)
    const std::vector<double>& wall_history() const { return wall_history_; }       // (N*W x 3)
    const std::vector<double>& wall_fn() const { return wall_fn_; }                 // (N*W)
    const std::vector<double>& wall_correction() const { return mc_.wall_corr(); }  // (N*W), MC

    // Force of the particles on each wall, summed deterministically in the user's order:
    // (W x 3) [N].
    std::vector<double> wall_forces() const;

    // Pair geometry of the current state (minimum image): d = x_i - x_j, overlap, unit n.
    struct PairGeom {
        Vec3 d, dv, n;
        double dist, delta;
    };
    PairGeom pair_geometry(Index q) const;

    // mixed constants of internal particles a, b (or a and wall w)
    PairMaterial pair_material(Index a, Index b) const {
        return pair_mat_[work().material[a] * materials_.size() + work().material[b]];
    }
    PairMaterial wall_material(Index a, int w) const {
        return wall_mat_[work().material[a] * walls_.size() + w];
    }

    // checkpoint.hpp: the state beyond particles and walls, captured and restored (validated)
    friend RestartState capture_restart(const Simulation& sim);
    friend void restore_restart(Simulation& sim, const RestartState& state);

private:
    void step();
    void evaluate(bool update_history);
    void accumulate_energy();  // the step's works into ledger_ (energy.cpp)
    // Rebuild the neighbour list now (re-sorting the working copy first when spatial_sort is
    // on), carrying the persistent per-pair fields.
    void rebuild_neighbors();
    // Particle order: src[m] = the internal particle that moves to position m. Permutes the
    // working copy and the per-(particle, wall) rows, renumbers the neighbour list (history
    // carried, reversed pairs negated). The identity order drops the working copy.
    void reorder(const std::vector<Index>& src);
    // per-(particle, wall) rows: row m takes the rows of particle src[m] (a permutation)
    void permute_wall_rows(const std::vector<Index>& src);
    // Install an internal order (internal k -> user index; empty = identity) with the working
    // copy gathered from the user-order particles (checkpoint restore).
    void adopt_order(const std::vector<Index>& order);
    Particles& work() { return sorted_ ? w_ : p_; }
    const Particles& work() const { return sorted_ ? w_ : p_; }
    void pull();          // user order -> working copy: x, v, omega (the views are writeable)
    void push();          // working copy -> user order: x, v, omega, f, torque
    void copy_statics();  // user order -> working copy: radius, mass, inverses
    std::vector<PairField> pair_fields();
    McContext mc_context() const;
    // force stages (force_stages.cpp)
    template <class Law, bool Friction, bool MC>
    void pair_stage(const Law& law, bool update_history);
    template <class Law, bool Friction, bool MC>
    void pair_row(const Law& law, Index i, bool update_history, parallel::ArgMax& ov,
                  parallel::ArgMax& st);
    struct PairGeometry {
        Vec3 d = Vec3::Zero();   // x_i - x_j, minimum image (pairwise path only) [m]
        Vec3 dv = Vec3::Zero();  // v_i - v_j [m/s]
        double dist = 0.0;       // |d| (0 when rejected) [m]
        double corr = 0.0;       // multi-contact correction w_i + w_j [m]
        bool open = true;        // no geometric contact and no correction holding it
    };
    template <bool MC>
    PairGeometry pair_geometry_for(Index q, const Vec3& xj, const Vec3& vj, const Vec3& xi,
                                   const Vec3& vi, double rsum, const Box::Image& im) const;
    // the contact kernel's constants of the model and step, as values (history_contact)
    struct KernelConsts {
        double zeta, mu, tangential_ratio, tangential_damping, dt;
    };
    KernelConsts kernel_consts() const {
        return {zeta_, model_.friction, model_.tangential_ratio, model_.tangential_damping, dt_};
    }
    template <bool Friction>
    void clear_pair(Index q, bool update_history);
    template <class Law, bool Friction>
    static ContactResult history_contact(const Law& law, const KernelConsts& kc,
                                         const ContactState& cs, double* history,
                                         bool update_history);
    template <class Law, bool Friction, bool MC>
    void gather_stage(const Law& law, bool update_history);
    template <class Law, bool Friction, bool MC>
    void wall_contacts(const Law& law, Index k, bool update_history, Vec3& f, Vec3& t,
                       parallel::ArgMax& ov, parallel::ArgMax& st);
    Vec3 conjugate_force(Index k) const;  // conservative multi-contact closure, particle k
    void merge_guards(const std::vector<parallel::ArgMax>& ov,
                      const std::vector<parallel::ArgMax>& st);
    static void offer_guards(parallel::ArgMax& ov, parallel::ArgMax& st, double delta, double r_min,
                             double s_n, double m_eff, Index a, Index b);
    // particles outside the box on an open axis after the drift: count, first internal index
    struct LostCount {
        Index n, first;
    };
    LostCount kick_drift();
    Index kick_check();
    bool outside_open_extent(const Particles& P, Index k) const;
    // lost particles found by the drift: SimulationError (kind "lost") or removal
    void handle_lost(const LostCount& count);
    void refresh_tables();
    void resize_pair_arrays();
    void check_guards(Index first_non_finite);
    std::string describe(Index k) const;  // "particle u (id i)" of internal index k

    Particles p_;               // the user's order (the API's views)
    Particles w_;               // working copy in internal order (only while sorted_)
    std::vector<Index> order_;  // (N) internal k -> user index (only while sorted_)
    std::vector<Index> rank_;   // (N) user index -> internal k (only while sorted_)
    bool sorted_ = false;       // the working copy is in use
    bool spatial_sort_ = true;
    std::int64_t n_reorders_ = 0;
    Box box_;
    ContactModelParams model_;
    MultiContactStage mc_;  // the multi-contact stage and its arrays (multicontact.hpp)
    std::vector<Material> materials_;
    std::vector<PatchKernelTable> patch_tables_;  // (M) or empty: MCKernel::sphere_patch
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
    LostPolicy lost_policy_ = LostPolicy::error;
    std::vector<std::int64_t> lost_ids_, lost_steps_;
    double drag_ = 0.0;
    bool forces_valid_ = false;
    EnergyLedger ledger_;

    std::vector<PairMaterial> pair_mat_;  // (M x M)
    std::vector<PairMaterial> wall_mat_;  // (M x W)

    // per pair (neighbour-list index); the per-particle sums of i's own row go straight into
    // the working copy's f and torque in the pair stage, so the gather reads only what j needs
    std::vector<double> pair_force_;    // (P x 3) force on i by j [N] (j gets -force)
    std::vector<double> pair_torque_;   // (P x 3) torque on j [N m]             (friction only)
    std::vector<double> pair_fn_;       // (P) normal force of the last evaluation [N]
    std::vector<double> pair_history_;  // (P x 3) tangential spring [m]         (friction only)
    // per (particle, wall)
    std::vector<double> wall_force_;    // (N*W x 3) force of wall w on particle k [N]
    std::vector<double> wall_fn_;       // (N*W) [N]
    std::vector<double> wall_history_;  // (N*W x 3) [m]                        (friction only)
};

}  // namespace mcdem
