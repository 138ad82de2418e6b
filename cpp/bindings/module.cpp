// pybind11 bindings: the only file that includes pybind11. Arrays cross without copies:
// state views are numpy arrays over engine memory whose base is the Simulation object
// (keeping it alive); arrays whose content is an invariant of the engine are read-only.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <type_traits>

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

template <class T>
struct is_vector : std::false_type {};
template <class T>
struct is_vector<std::vector<T>> : std::true_type {};

// One RestartState field to Python: a vector as a copied array ((n / 3, 3) for columns 3),
// a scalar as itself.
template <class T>
py::object to_python(const std::vector<T>& v, int columns) {
    const py::ssize_t n = static_cast<py::ssize_t>(v.size());
    return columns == 3 ? copy_of(v, {n / 3, 3}) : copy_of(v, {n});
}
template <class T>
py::object to_python(const T& x, int) {
    return py::cast(x);
}
// ...and back (any numeric dtype and shape, flattened; a scalar by its type).
template <class T>
void from_python(py::handle h, std::vector<T>& v) {
    v = vector_of<T>(h);
}
template <class T>
void from_python(py::handle h, T& x) {
    x = h.cast<T>();
}

// A zero-copy view of one particle field as a property of the Simulation (base = the
// Simulation object, so the array keeps it alive): (N) or (N, 3).
template <class T>
void bind_view(py::class_<Simulation>& cls, const char* name, std::vector<T> Particles::* field,
               bool rows3, bool writeable) {
    cls.def_property_readonly(name, [field, rows3, writeable](py::object self) {
        Particles& p = self.cast<Simulation&>().particles();
        const py::ssize_t n = p.size();
        return rows3 ? view(p.*field, {n, 3}, self, writeable)
                     : view(p.*field, {n}, self, writeable);
    });
}

// Simulation::add_particles from arrays: positions (N, 3), radii (N), the optional arrays
// (None: zero velocities and spins, the material's density, ids = the particle indices)
void add_particles(Simulation& s, const CArray& x, const CArray& r, py::object v, py::object w,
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
    s.add_particles(static_cast<Index>(n), x.data(), r.data(), vp, wp, rp, material, ip);
}

// C++ errors as Python exceptions: InputError (a ValueError) is registered here;
// SimulationError is the class of mcdem/errors.py, built with its step, particles, kind and
// wall.
void bind_errors(py::module_& m) {
    static py::exception<InputError> input_error(m, "InputError", PyExc_ValueError);
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const SimulationError& e) {
            // the Python class lives in mcdem/errors.py (imported with the package)
            const py::object type = py::module_::import("mcdem.errors").attr("SimulationError");
            py::list particles;  // the particles involved, -1 (none) left out
            for (const Index k : {e.particle_a, e.particle_b})
                if (k >= 0) particles.append(k);
            const py::object wall = e.wall >= 0 ? py::object(py::int_(e.wall)) : py::none();
            const py::object inst = type(e.what(), e.step, particles, e.kind, wall);
            PyErr_SetObject(type.ptr(), inst.ptr());
        } catch (const InputError& e) {
            PyErr_SetString(input_error.ptr(), e.what());
        }
    });
}

void bind_enums(py::module_& m) {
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
    py::enum_<MCKernel>(m, "MCKernel")
        .value("halfspace", MCKernel::halfspace)
        .value("sphere_patch", MCKernel::sphere_patch);
    py::enum_<MCOnset>(m, "MCOnset")
        .value("geometric", MCOnset::geometric)
        .value("deformed", MCOnset::deformed);
    py::enum_<MCContactPoints>(m, "MCContactPoints")
        .value("lens", MCContactPoints::lens)
        .value("surface", MCContactPoints::surface);
}

// parameter structs, the box and the free functions of the contact laws and threads
void bind_parameters(py::module_& m) {
    py::class_<Material>(m, "Material")
        .def(py::init<>())
        .def_readwrite("youngs_modulus", &Material::youngs_modulus)
        .def_readwrite("poisson_ratio", &Material::poisson_ratio)
        .def_readwrite("density", &Material::density);

    py::class_<ContactModelParams>(m, "ContactModelParams")
        .def(py::init<>())
        .def_readwrite("normal", &ContactModelParams::normal)
        .def_readwrite("hooke_stiffness", &ContactModelParams::hooke_stiffness)
        .def_readwrite("tangential_ratio", &ContactModelParams::tangential_ratio)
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
        .def_readwrite("kernel", &MultiContactParams::kernel)
        .def_readwrite("tolerance", &MultiContactParams::tolerance)
        .def_readwrite("max_iterations", &MultiContactParams::max_iterations)
        .def_readwrite("relaxation", &MultiContactParams::relaxation)
        .def_readwrite("runaway_ratio", &MultiContactParams::runaway_ratio)
        .def_readwrite("kernel_refresh", &MultiContactParams::kernel_refresh)
        .def_readwrite("conservative", &MultiContactParams::conservative)
        .def_readwrite("onset", &MultiContactParams::onset);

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
}

// running, and what a run gives: observables, contacts, diagnostics, stage timers
void bind_run_and_results(py::class_<Simulation>& sim) {
    sim.def("run", &Simulation::run, py::call_guard<py::gil_scoped_release>())
        .def("evaluate_forces", &Simulation::evaluate_forces,
             py::call_guard<py::gil_scoped_release>())
        .def("wall_forces",
             [](const Simulation& s) {
                 return copy_of(s.wall_forces(), {static_cast<py::ssize_t>(s.walls().size()), 3});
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
        .def_property(
            "energy_tracking", [](const Simulation& s) { return s.energy_ledger().on; },
            &Simulation::set_energy_tracking)
        .def("energy_ledger",
             [](const Simulation& s) {
                 // the accumulated works (energy.hpp) and the energies at the start; None: off
                 const EnergyLedger& L = s.energy_ledger();
                 if (!L.on) return py::object(py::none());
                 static const char* work[kLedgerTerms] = {
                     "normal_elastic_work", "normal_damping_work",
                     "tangential_work",     "shear_contact_work",
                     "shear_kinetic_work",  "wall_work",
                     "gravity_work",        "drag_work"};
                 static const char* start[kLedgerEnergies] = {"kinetic_energy", "rotational_energy",
                                                              "normal_energy", "tangential_energy",
                                                              "gravity_energy"};
                 py::dict d, s0;
                 for (int t = 0; t < kLedgerTerms; ++t) d[work[t]] = L.work[t];
                 for (int t = 0; t < kLedgerEnergies; ++t) s0[start[t]] = L.start[t];
                 d["start"] = s0;
                 d["start_time"] = L.start_time;
                 d["start_step"] = L.start_step;
                 return py::object(d);
             })
        .def_property("spatial_sort", &Simulation::spatial_sort, &Simulation::set_spatial_sort)
        .def_property(
            "stage_timing", [](const Simulation& s) { return s.stage_timers().enabled; },
            &Simulation::set_stage_timing);
}

void bind_checkpoint(py::class_<Simulation>& sim) {
    // checkpoint support (checkpoint.hpp): the RestartState as a dict of arrays and scalars,
    // one entry per field of visit_restart_fields (the kernel cache's only while valid)
    sim.def("restart_state", [](const Simulation& s) {
        const RestartState r = capture_restart(s);
        py::dict d;
        auto put = [&](const char* name, const auto& field, int columns, bool) {
            d[name] = to_python(field, columns);
        };
        visit_restart_fields(r, put);
        if (r.mc_kernel_cache.valid) visit_kernel_cache_fields(r.mc_kernel_cache, put);
        return d;
    });
    sim.def("set_restart_state", [](Simulation& s, const py::dict& d) {
        RestartState r;
        auto get = [&](const char* name, auto& field, int, bool optional) {
            if (d.contains(name)) from_python(d[name], field);
            else if (!optional) throw InputError(std::string("restart state: no field ") + name);
        };
        visit_restart_fields(r, get);
        RestartState::KernelCache& K = r.mc_kernel_cache;
        K.valid = d.contains("mc_kcache_m");
        if (K.valid) visit_kernel_cache_fields(K, get);
        restore_restart(s, r);
    });
    // (name, is_array) of every field: a file stores arrays as datasets, scalars as attributes
    sim.def_static("restart_fields", [] {
        py::list fields;
        RestartState r;
        auto add = [&](const char* name, const auto& field, int, bool) {
            fields.append(py::make_tuple(name, is_vector<std::decay_t<decltype(field)>>::value));
        };
        visit_restart_fields(r, add);
        visit_kernel_cache_fields(r.mc_kernel_cache, add);
        return fields;
    });
}

void bind_state_views(py::class_<Simulation>& sim) {
    // the particle state (engine/state.py): read-only except velocities, angular velocities
    // and the positions of the edit context (the engine is told by mark_moved)
    bind_view(sim, "positions", &Particles::x, true, false);
    bind_view(sim, "positions_writeable", &Particles::x, true, true);
    bind_view(sim, "velocities", &Particles::v, true, true);
    bind_view(sim, "angular_velocities", &Particles::omega, true, true);
    bind_view(sim, "forces", &Particles::f, true, false);
    bind_view(sim, "torques", &Particles::torque, true, false);
    bind_view(sim, "radii", &Particles::radius, false, false);
    bind_view(sim, "masses", &Particles::mass, false, false);
    bind_view(sim, "ids", &Particles::id, false, false);
    bind_view(sim, "material_index", &Particles::material, false, false);
}

void bind_simulation(py::module_& m) {
    py::class_<Simulation> sim(m, "Simulation");
    sim.def(py::init<const Box&, const ContactModelParams&, const MultiContactParams&, double>())
        .def("add_material", &Simulation::add_material)
        .def(
            "set_patch_kernel",
            [](Simulation& s, int material, py::array_t<double, py::array::c_style> coupling,
               py::array_t<double, py::array::c_style> self_reg, double c_log, double dtheta,
               double dalpha) {
                if (coupling.ndim() != 2 || self_reg.ndim() != 1)
                    throw InputError("set_patch_kernel: coupling (n_theta, n_alpha), self_reg "
                                     "(n_alpha)");
                PatchKernelTable t;
                t.n_theta = static_cast<int>(coupling.shape(0));
                t.n_alpha = static_cast<int>(coupling.shape(1));
                t.dtheta = dtheta;
                t.dalpha = dalpha;
                t.c_log = c_log;
                t.coupling.assign(coupling.data(), coupling.data() + coupling.size());
                t.self_reg.assign(self_reg.data(), self_reg.data() + self_reg.size());
                s.set_patch_kernel(material, t);
            },
            py::arg("material"), py::arg("coupling"), py::arg("self_reg"), py::arg("c_log"),
            py::arg("dtheta"), py::arg("dalpha"))
        .def("add_particles", &add_particles, py::arg("positions").noconvert(),
             py::arg("radii").noconvert(), py::arg("velocities") = py::none(),
             py::arg("angular_velocities") = py::none(), py::arg("densities") = py::none(),
             py::arg("material") = 0, py::arg("ids") = py::none())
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
        .def_property_readonly("forces_valid", &Simulation::forces_valid);
    bind_run_and_results(sim);
    bind_state_views(sim);
    bind_checkpoint(sim);
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = "mcdem compiled engine (internal; use the mcdem package)";
    bind_errors(m);
    bind_enums(m);
    bind_parameters(m);
    bind_simulation(m);
}
