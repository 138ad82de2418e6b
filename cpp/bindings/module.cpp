// pybind11 bindings: the only file that includes pybind11. Arrays cross without copies:
// state views are numpy arrays over engine memory whose base is the Simulation object
// (keeping it alive); arrays whose content is an invariant of the engine are read-only.
#include <pybind11/eval.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "mcdem/checkpoint.hpp"
#include "mcdem/multicontact.hpp"
#include "mcdem/observables.hpp"
#include "mcdem/parallel.hpp"
#include "mcdem/simulation.hpp"

namespace py = pybind11;
using namespace mcdem;

namespace {

using CArray = py::array_t<double, py::array::c_style>;

template <class T>
py::array view(std::vector<T>& v, std::vector<py::ssize_t> shape, py::handle owner,
               bool writeable) {
    std::vector<py::ssize_t> strides(shape.size());
    py::ssize_t s = sizeof(T);
    for (int k = static_cast<int>(shape.size()) - 1; k >= 0; --k) {
        strides[k] = s;
        s *= shape[k];
    }
    py::array a(py::dtype::of<T>(), shape, strides, v.data(), owner);
    if (!writeable)
        py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
    return a;
}

template <class T>
py::array copy_of(const std::vector<T>& v, std::vector<py::ssize_t> shape) {
    py::array_t<T> a(shape);
    std::copy(v.begin(), v.end(), a.mutable_data());
    return a;
}

Vec3 vec3(const std::array<double, 3>& a) { return Vec3(a[0], a[1], a[2]); }
std::array<double, 3> arr3(const Vec3& v) { return {v[0], v[1], v[2]}; }

py::array mat3(const Mat3& m) {
    py::array_t<double> a({3, 3});
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) a.mutable_at(r, c) = m(r, c);
    return a;
}

void check_rows(const CArray& a, py::ssize_t n, const char* name) {
    if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 3)
        throw InputError(std::string(name) + ": expected shape (" + std::to_string(n) + ", 3)");
}

template <class T>
std::vector<T> vector_of(py::handle h) {
    const auto a = h.cast<py::array_t<T, py::array::c_style | py::array::forcecast>>();
    return std::vector<T>(a.data(), a.data() + a.size());
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = "mcdem compiled engine (internal; use the mcdem package)";

    static py::exception<InputError> input_error(m, "InputError", PyExc_ValueError);
    static py::object sim_error_type;
    {
        py::object builtins = py::module_::import("builtins");
        py::dict ns;
        py::exec(R"(
class SimulationError(RuntimeError):
    """A numerical failure during a run (NaN, overlap past the guard, multi-contact runaway).

    Attributes: step (int), particles (tuple of particle indices; a wall is -(w+1)), kind (str).
    """
    def __init__(self, message, step=-1, particles=(), kind=""):
        super().__init__(message)
        self.step = step
        self.particles = tuple(particles)
        self.kind = kind
)",
                 ns, ns);
        sim_error_type = ns["SimulationError"];
        sim_error_type.attr("__module__") = "mcdem";
        m.attr("SimulationError") = sim_error_type;
    }
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const SimulationError& e) {
            py::tuple parts = py::make_tuple(e.particle_a, e.particle_b);
            py::object inst = sim_error_type(e.what(), e.step, parts, e.kind);
            PyErr_SetObject(sim_error_type.ptr(), inst.ptr());
        } catch (const InputError& e) {
            PyErr_SetString(input_error.ptr(), e.what());
        }
    });

    py::enum_<NormalLawKind> normal_law(m, "NormalLaw");
    for (int k = 0; k < kNumNormalLaws; ++k)
        normal_law.value(kNormalLawNames[k], static_cast<NormalLawKind>(k));
    py::enum_<MCMode>(m, "MCMode")
        .value("explicit", MCMode::explicit_lag)
        .value("implicit", MCMode::implicit);
    py::enum_<MprScope>(m, "MprScope").value("sum", MprScope::sum).value("term", MprScope::term);
    py::enum_<MprSide>(m, "MprSide")
        .value("per_side", MprSide::per_side)
        .value("combined", MprSide::combined);
    py::enum_<MprSign>(m, "MprSign")
        .value("signed", MprSign::signed_value)
        .value("absolute", MprSign::absolute);
    py::enum_<MprAction>(m, "MprAction")
        .value("fallback", MprAction::fallback)
        .value("cap", MprAction::cap);
    py::enum_<LostPolicy>(m, "LostPolicy")
        .value("error", LostPolicy::error)
        .value("remove", LostPolicy::remove);
    py::enum_<MCContactPoints>(m, "MCContactPoints")
        .value("lens", MCContactPoints::lens)
        .value("surface", MCContactPoints::surface);

    py::class_<Material>(m, "Material")
        .def(py::init<>())
        .def_readwrite("youngs_modulus", &Material::youngs_modulus)
        .def_readwrite("poisson_ratio", &Material::poisson_ratio)
        .def_readwrite("density", &Material::density);

    py::class_<ContactModelParams>(m, "ContactModelParams")
        .def(py::init<>())
        .def_readwrite("normal", &ContactModelParams::normal)
        .def_readwrite("hooke_stiffness", &ContactModelParams::hooke_stiffness)
        .def_readwrite("kt_ratio", &ContactModelParams::kt_ratio)
        .def_readwrite("restitution", &ContactModelParams::restitution)
        .def_readwrite("friction", &ContactModelParams::friction)
        .def_readwrite("tangential_damping", &ContactModelParams::tangential_damping);

    py::class_<MultiContactParams>(m, "MultiContactParams")
        .def(py::init<>())
        .def_readwrite("enabled", &MultiContactParams::enabled)
        .def_readwrite("gamma", &MultiContactParams::gamma)
        .def_readwrite("mode", &MultiContactParams::mode)
        .def_readwrite("mpr", &MultiContactParams::mpr)
        .def_readwrite("scope", &MultiContactParams::scope)
        .def_readwrite("side", &MultiContactParams::side)
        .def_readwrite("sign", &MultiContactParams::sign)
        .def_readwrite("action", &MultiContactParams::action)
        .def_readwrite("contact_points", &MultiContactParams::contact_points)
        .def_readwrite("tolerance", &MultiContactParams::tolerance)
        .def_readwrite("max_iterations", &MultiContactParams::max_iterations)
        .def_readwrite("relaxation", &MultiContactParams::relaxation)
        .def_readwrite("runaway_ratio", &MultiContactParams::runaway_ratio)
        .def_readwrite("kernel_refresh", &MultiContactParams::kernel_refresh);

    py::class_<Box>(m, "Box")
        .def(py::init<>())
        .def_property(
            "lower", [](const Box& b) { return arr3(b.lower); },
            [](Box& b, std::array<double, 3> v) { b.lower = vec3(v); })
        .def_property(
            "upper", [](const Box& b) { return arr3(b.upper); },
            [](Box& b, std::array<double, 3> v) { b.upper = vec3(v); })
        .def_property(
            "periodic",
            [](const Box& b) {
                return std::array<bool, 3>{b.periodic[0], b.periodic[1], b.periodic[2]};
            },
            [](Box& b, std::array<bool, 3> v) {
                for (int a = 0; a < 3; ++a) b.periodic[a] = v[a];
            })
        .def_readwrite("shear_rate", &Box::shear_rate)
        .def_readwrite("shear_offset", &Box::shear_offset)
        .def("minimum_image",
             [](const Box& b, std::array<double, 3> d, std::array<double, 3> dv) {
                 Vec3 dd = vec3(d), vv = vec3(dv);
                 b.minimum_image(dd, vv);
                 return py::make_tuple(arr3(dd), arr3(vv));
             })
        .def("wrap", [](const Box& b, std::array<double, 3> x, std::array<double, 3> v) {
            b.wrap(x.data(), v.data());
            return py::make_tuple(x, v);
        });

    m.def("damping_ratio_from_restitution", &damping_ratio_from_restitution, py::arg("law"),
          py::arg("restitution"));
    m.def("restitution_from_damping_ratio", &restitution_from_damping_ratio, py::arg("law"),
          py::arg("zeta"));
    m.def(
        "boussinesq_influence",
        [](std::array<double, 3> nk, std::array<double, 3> nc, std::array<double, 3> xk,
           std::array<double, 3> xc, double a_k, double E, double nu, double gamma) {
            return boussinesq_influence(vec3(nk), vec3(nc), vec3(xk), vec3(xc), a_k, E, nu, gamma);
        },
        py::arg("n_k"), py::arg("n_c"), py::arg("x_k"), py::arg("x_c"), py::arg("a_k"),
        py::arg("youngs_modulus"), py::arg("poisson_ratio"), py::arg("gamma"));
    m.def("set_num_threads", &parallel::set_num_threads);
    m.def("get_max_threads", &parallel::max_threads);

    py::class_<Simulation>(m, "Simulation")
        .def(py::init<const Box&, const ContactModelParams&, const MultiContactParams&, double>())
        .def("add_material", &Simulation::add_material)
        .def(
            "add_particles",
            [](Simulation& s, const CArray& x, const CArray& r, py::object v, py::object w,
               py::object rho, int material, py::object ids) {
                const py::ssize_t n = r.size();
                check_rows(x, n, "positions");
                const double* vp = nullptr;
                const double* wp = nullptr;
                const double* rp = nullptr;
                const std::int64_t* ip = nullptr;
                CArray va, wa, ra;
                py::array_t<std::int64_t, py::array::c_style> ia;
                if (!v.is_none()) {
                    va = v.cast<CArray>();
                    check_rows(va, n, "velocities");
                    vp = va.data();
                }
                if (!w.is_none()) {
                    wa = w.cast<CArray>();
                    check_rows(wa, n, "angular_velocities");
                    wp = wa.data();
                }
                if (!rho.is_none()) {
                    ra = rho.cast<CArray>();
                    if (ra.size() != n) throw InputError("densities: wrong length");
                    rp = ra.data();
                }
                if (!ids.is_none()) {
                    ia = ids.cast<py::array_t<std::int64_t, py::array::c_style>>();
                    if (ia.size() != n) throw InputError("ids: wrong length");
                    ip = ia.data();
                }
                s.add_particles(static_cast<Index>(n), x.data(), r.data(), vp, wp, rp, material,
                                ip);
            },
            py::arg("positions").noconvert(), py::arg("radii").noconvert(),
            py::arg("velocities") = py::none(), py::arg("angular_velocities") = py::none(),
            py::arg("densities") = py::none(), py::arg("material") = 0, py::arg("ids") = py::none())
        .def("add_wall", [](Simulation& s, std::array<double, 3> p, std::array<double, 3> n,
                            std::array<double, 3> v,
                            int mat) { return s.add_wall(vec3(p), vec3(n), vec3(v), mat); })
        .def("set_wall_velocity",
             [](Simulation& s, int w, std::array<double, 3> v) { s.set_wall_velocity(w, vec3(v)); })
        .def("set_wall_point",
             [](Simulation& s, int w, std::array<double, 3> p) { s.set_wall_point(w, vec3(p)); })
        .def("wall_point", [](const Simulation& s, int w) { return arr3(s.walls().at(w).point); })
        .def("wall_normal", [](const Simulation& s, int w) { return arr3(s.walls().at(w).normal); })
        .def("wall_velocity",
             [](const Simulation& s, int w) { return arr3(s.walls().at(w).velocity); })
        .def("wall_material", [](const Simulation& s, int w) { return s.walls().at(w).material; })
        .def_property_readonly("n_walls", [](const Simulation& s) { return s.walls().size(); })
        .def_property_readonly("n_particles",
                               [](const Simulation& s) { return s.particles().size(); })
        .def_property(
            "gravity", [](const Simulation& s) { return arr3(s.gravity()); },
            [](Simulation& s, std::array<double, 3> g) { s.set_gravity(vec3(g)); })
        .def_property("dt", &Simulation::dt, &Simulation::set_dt)
        .def_property("skin", &Simulation::skin, &Simulation::set_skin)
        .def_property("max_overlap_ratio", &Simulation::max_overlap_ratio,
                      &Simulation::set_max_overlap_ratio)
        .def_property("lost_policy", &Simulation::lost_policy, &Simulation::set_lost_policy)
        .def("remove_particles", &Simulation::remove_particles)
        .def("lost_ids",
             [](const Simulation& s) {
                 return copy_of(s.lost_ids(), {static_cast<py::ssize_t>(s.lost_ids().size())});
             })
        .def("lost_steps",
             [](const Simulation& s) {
                 return copy_of(s.lost_steps(), {static_cast<py::ssize_t>(s.lost_steps().size())});
             })
        .def_property_readonly("time", &Simulation::time)
        .def_property_readonly("step", &Simulation::step_count)
        .def_property_readonly("zeta", &Simulation::zeta)
        .def_property_readonly("box", &Simulation::box)
        .def_property_readonly("model", &Simulation::model)
        .def_property_readonly("multicontact", &Simulation::multicontact)
        .def("set_box", &Simulation::set_box)
        .def("set_model", &Simulation::set_model)
        .def("set_time", &Simulation::set_time)
        .def(
            "set_radii",
            [](Simulation& s, const CArray& r) {
                if (r.size() != s.particles().size()) throw InputError("radii: wrong length");
                s.set_radii(r.data());
            },
            py::arg("radii").noconvert())
        .def("mark_moved", &Simulation::mark_moved)
        .def(
            "set_masses",
            [](Simulation& s, const CArray& m) {
                if (m.size() != s.particles().size()) throw InputError("masses: wrong length");
                s.set_masses(m.data());
            },
            py::arg("masses").noconvert())
        .def_property("background_damping", &Simulation::background_damping,
                      &Simulation::set_background_damping)
        .def_property_readonly("forces_valid", &Simulation::forces_valid)
        .def("run", &Simulation::run, py::call_guard<py::gil_scoped_release>())
        .def("evaluate_forces", &Simulation::evaluate_forces,
             py::call_guard<py::gil_scoped_release>())
        .def("wall_forces",
             [](const Simulation& s) {
                 return copy_of(s.wall_forces(), {static_cast<py::ssize_t>(s.walls().size()), 3});
             })
        // zero-copy views (base = the Simulation object)
        .def("view",
             [](py::object self, const std::string& name) -> py::array {
                 Simulation& s = self.cast<Simulation&>();
                 Particles& p = s.particles();
                 const py::ssize_t n = p.size();
                 if (name == "positions") return view(p.x, {n, 3}, self, false);
                 if (name == "velocities") return view(p.v, {n, 3}, self, true);
                 if (name == "angular_velocities") return view(p.omega, {n, 3}, self, true);
                 if (name == "forces") return view(p.f, {n, 3}, self, false);
                 if (name == "torques") return view(p.torque, {n, 3}, self, false);
                 if (name == "radii") return view(p.radius, {n}, self, false);
                 if (name == "masses") return view(p.mass, {n}, self, false);
                 if (name == "ids") return view(p.id, {n}, self, false);
                 if (name == "material_index") return view(p.material, {n}, self, false);
                 if (name == "positions_writeable") return view(p.x, {n, 3}, self, true);
                 throw InputError("unknown state array '" + name + "'");
             })
        .def("observables",
             [](const Simulation& s) {
                 const Observables o = compute_observables(s);
                 py::dict d;
                 d["virial_contact"] = mat3(o.virial_contact);
                 d["virial_kinetic"] = mat3(o.virial_kinetic);
                 d["kinetic_energy"] = o.kinetic_energy;
                 d["rotational_energy"] = o.rotational_energy;
                 d["normal_energy"] = o.normal_energy;
                 d["tangential_energy"] = o.tangential_energy;
                 d["gravity_energy"] = o.gravity_energy;
                 d["n_pair_contacts"] = o.n_pair_contacts;
                 d["n_wall_contacts"] = o.n_wall_contacts;
                 d["max_overlap_ratio"] = o.max_overlap_ratio;
                 return d;
             })
        .def("contacts",
             [](const Simulation& s) {
                 const ContactTable t = contact_table(s);
                 const py::ssize_t c = t.i.size();
                 py::dict d;
                 d["i"] = copy_of(t.i, {c});
                 d["j"] = copy_of(t.j, {c});
                 d["force"] = copy_of(t.force, {c, 3});
                 d["branch"] = copy_of(t.branch, {c, 3});
                 d["normal"] = copy_of(t.normal, {c, 3});
                 d["overlap"] = copy_of(t.overlap, {c});
                 d["correction"] = copy_of(t.correction, {c});
                 return d;
             })
        .def("diagnostics",
             [](const Simulation& s) {
                 const Diagnostics& g = s.diagnostics();
                 py::dict d;
                 d["max_overlap_ratio"] = g.max_overlap_ratio;
                 d["overlap_pair"] = py::make_tuple(g.overlap_a, g.overlap_b);
                 d["max_omega_dt"] = g.max_omega_dt;
                 d["stiff_pair"] = py::make_tuple(g.stiff_a, g.stiff_b);
                 d["max_mc_ratio"] = g.max_mc_ratio;
                 d["mc_particle"] = g.mc_particle;
                 d["n_switched"] = g.n_switched;
                 d["implicit_residual"] = g.implicit_residual;
                 d["implicit_iterations"] = g.implicit_iterations;
                 d["implicit_relaxation"] = g.implicit_relaxation;
                 d["n_pairs"] = s.neighbors().n_pairs();
                 d["n_builds"] = s.neighbors().n_builds;
                 d["n_sorts"] = s.n_reorders();
                 d["threads"] = g.threads;
                 const StageTimers& t = s.stage_timers();
                 if (t.enabled) {
                     py::dict sec, calls;
                     for (int k = 0; k < kNumStages; ++k) {
                         sec[kStageNames[k]] = t.seconds[k];
                         calls[kStageNames[k]] = t.calls[k];
                     }
                     d["stage_seconds"] = sec;
                     d["stage_calls"] = calls;
                 }
                 return d;
             })
        .def_property("spatial_sort", &Simulation::spatial_sort, &Simulation::set_spatial_sort)
        .def_property(
            "stage_timing", [](const Simulation& s) { return s.stage_timers().enabled; },
            &Simulation::set_stage_timing)
        // checkpoint support (checkpoint.hpp): the RestartState as a dict of arrays and scalars
        .def("restart_state",
             [](const Simulation& s) {
                 const RestartState r = capture_restart(s);
                 auto flat = [](const auto& v) {
                     return copy_of(v, {static_cast<py::ssize_t>(v.size())});
                 };
                 auto rows3 = [](const std::vector<double>& v) {
                     return copy_of(v, {static_cast<py::ssize_t>(v.size() / 3), 3});
                 };
                 py::dict d;
                 d["order"] = flat(r.order);
                 d["forces"] = rows3(r.forces);
                 d["torques"] = rows3(r.torques);
                 d["nl_offsets"] = flat(r.nl_offsets);
                 d["nl_j"] = flat(r.nl_j);
                 d["nl_disp"] = flat(r.nl_disp);
                 d["nl_time_since_build"] = r.nl_time_since_build;
                 d["nl_r_cut_max"] = r.nl_r_cut_max;
                 d["nl_max_disp2"] = r.nl_max_disp2;
                 d["nl_dirty"] = r.nl_dirty;
                 d["nl_n_builds"] = r.nl_n_builds;
                 d["pair_fn"] = flat(r.pair_fn);
                 d["pair_history"] = flat(r.pair_history);
                 d["wall_fn"] = flat(r.wall_fn);
                 d["wall_history"] = flat(r.wall_history);
                 d["pair_force"] = rows3(r.pair_force);
                 d["wall_force"] = rows3(r.wall_force);
                 d["pair_correction"] = flat(r.pair_correction);
                 d["wall_correction"] = flat(r.wall_correction);
                 d["shear_offset"] = r.shear_offset;
                 d["forces_valid"] = r.forces_valid;
                 const RestartState::KernelCache& K = r.mc_kernel_cache;
                 if (K.valid) {
                     d["mc_kcache_sig"] = flat(std::vector<std::int64_t>{
                         K.n_builds, K.n, K.n_pairs, K.n_walls, K.contact_points});
                     d["mc_kcache_gamma"] = flat(std::vector<double>{K.gamma});
                     d["mc_kcache_m"] = flat(K.m);
                     d["mc_kcache_f"] = flat(K.f);
                     d["mc_kcache_k"] = flat(K.k);
                 }
                 return d;
             })
        .def("set_restart_state", [](Simulation& s, py::dict d) {
            RestartState r;
            // absent in checkpoints written before the engine sorted: the identity
            if (d.contains("order")) r.order = vector_of<Index>(d["order"]);
            r.forces = vector_of<double>(d["forces"]);
            r.torques = vector_of<double>(d["torques"]);
            r.nl_offsets = vector_of<Index>(d["nl_offsets"]);
            r.nl_j = vector_of<Index>(d["nl_j"]);
            r.nl_disp = vector_of<double>(d["nl_disp"]);
            r.nl_time_since_build = d["nl_time_since_build"].cast<double>();
            r.nl_r_cut_max = d["nl_r_cut_max"].cast<double>();
            // absent in checkpoints written before these fields: recompute / assume clean
            r.nl_max_disp2 = d.contains("nl_max_disp2") ? d["nl_max_disp2"].cast<double>() : -1.0;
            r.nl_dirty = d.contains("nl_dirty") ? d["nl_dirty"].cast<bool>() : false;
            r.nl_n_builds = d["nl_n_builds"].cast<std::int64_t>();
            r.pair_fn = vector_of<double>(d["pair_fn"]);
            r.pair_history = vector_of<double>(d["pair_history"]);
            r.wall_fn = vector_of<double>(d["wall_fn"]);
            r.wall_history = vector_of<double>(d["wall_history"]);
            r.pair_force = vector_of<double>(d["pair_force"]);
            r.wall_force = vector_of<double>(d["wall_force"]);
            r.pair_correction = vector_of<double>(d["pair_correction"]);
            r.wall_correction = vector_of<double>(d["wall_correction"]);
            r.shear_offset = d["shear_offset"].cast<double>();
            r.forces_valid = d["forces_valid"].cast<bool>();
            if (d.contains("mc_kcache_sig")) {
                RestartState::KernelCache& K = r.mc_kernel_cache;
                const std::vector<std::int64_t> sig = vector_of<std::int64_t>(d["mc_kcache_sig"]);
                const std::vector<double> gamma = vector_of<double>(d["mc_kcache_gamma"]);
                if (sig.size() != 5 || gamma.size() != 1)
                    throw InputError("restart state: mc_kcache_sig needs 5 values (n_builds, n, "
                                     "n_pairs, n_walls, contact_points) and mc_kcache_gamma 1");
                K.valid = true;
                K.n_builds = sig[0];
                K.n = sig[1];
                K.n_pairs = sig[2];
                K.n_walls = sig[3];
                K.contact_points = static_cast<int>(sig[4]);
                K.gamma = gamma[0];
                K.m = vector_of<std::int64_t>(d["mc_kcache_m"]);
                K.f = vector_of<std::int64_t>(d["mc_kcache_f"]);
                K.k = vector_of<double>(d["mc_kcache_k"]);
            }
            restore_restart(s, r);
        });
}
