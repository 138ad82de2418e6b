// mcdem/contact/registry.hpp — the one list of normal laws, and the dispatch on it.
//
// Each line X(name, Law) of MCDEM_NORMAL_LAWS gives:
//   NormalLawKind::name     the enumerator (ContactModelParams::normal), in list order
//   kNormalLawNames[kind]   "name": the Python enum value mcdem._core.NormalLaw.name
//   with_normal_law / visit_normal_law   a run-time switch that calls f with Law, so each
//                           law-templated stage (step, observables, multi-contact,
//                           restitution) is instantiated once per line
// A law (contact/normal.hpp) is a struct with
//   force, energy, stiffness, tangential_stiffness   (PairMaterial, R* [m], delta [m] ...)
//   static Law from(const ContactModelParams&)       the law object of the model parameters
//   static double damping_ratio(double e)            zeta(e), e in (0, 1)   (damping.hpp)
//   static double restitution(double zeta)           e(zeta), zeta > 0
#pragma once

#include "mcdem/contact/normal.hpp"
#include "mcdem/types.hpp"

#include <string>

#define MCDEM_NORMAL_LAWS(X) \
    X(hooke, HookeLaw)       \
    X(hertz, HertzLaw)

namespace mcdem {

enum class NormalLawKind {
#define MCDEM_LAW_ENUM(name, Law) name,
    MCDEM_NORMAL_LAWS(MCDEM_LAW_ENUM)
#undef MCDEM_LAW_ENUM
};

inline constexpr const char* kNormalLawNames[] = {
#define MCDEM_LAW_NAME(name, Law) #name,
    MCDEM_NORMAL_LAWS(MCDEM_LAW_NAME)
#undef MCDEM_LAW_NAME
};
inline constexpr int kNumNormalLaws = sizeof(kNormalLawNames) / sizeof(kNormalLawNames[0]);

template <class Law>
struct LawType {
    using type = Law;
};

// f(LawType<Law>{}) for the law of `kind`: what depends on the law's type only.
template <class F>
decltype(auto) visit_normal_law(NormalLawKind kind, F&& f) {
    switch (kind) {
#define MCDEM_LAW_CASE(name, Law) \
    case NormalLawKind::name: return f(LawType<Law>{});
        MCDEM_NORMAL_LAWS(MCDEM_LAW_CASE)
#undef MCDEM_LAW_CASE
    }
    throw InputError("unknown normal law " + std::to_string(static_cast<int>(kind)));
}

// f(law) with the law object of the contact model parameters p (ContactModelParams).
template <class Params, class F>
decltype(auto) with_normal_law(const Params& p, F&& f) {
    return visit_normal_law(
        p.normal, [&](auto t) -> decltype(auto) { return f(decltype(t)::type::from(p)); });
}

}  // namespace mcdem
