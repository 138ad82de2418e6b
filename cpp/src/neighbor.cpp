#include "mcdem/neighbor.hpp"

#include "mcdem/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>

namespace mcdem {

namespace {

struct Grid {
    Vec3 lo;
    Vec3 h;
    int nc[3];
    bool periodic[3];
    int cell_coord(double x, int a) const {
        int c = static_cast<int>(std::floor((x - lo[a]) / h[a]));
        return std::clamp(c, 0, nc[a] - 1);
    }
    int flat(int cx, int cy, int cz) const { return (cz * nc[1] + cy) * nc[0] + cx; }
};

Grid make_grid(const Particles& p, const Box& box, double r_cut) {
    Grid g;
    const Index n = p.size();
    for (int a = 0; a < 3; ++a) {
        g.periodic[a] = box.periodic[a];
        double lo, hi;
        if (box.periodic[a]) {
            lo = box.lower[a];
            hi = box.upper[a];
            if (hi - lo < 2.0 * r_cut)
                throw InputError("box: periodic length along axis " + std::string(1, "xyz"[a]) +
                                 " (" + std::to_string(hi - lo) +
                                 " m) is shorter than twice the interaction cutoff (" +
                                 std::to_string(2.0 * r_cut) + " m = 2 (2 r_max + skin))");
        } else {
            lo = std::numeric_limits<double>::max();
            hi = -lo;
            for (Index k = 0; k < n; ++k) {
                lo = std::min(lo, p.x[3 * k + a]);
                hi = std::max(hi, p.x[3 * k + a]);
            }
            if (n == 0) lo = hi = 0.0;
            hi += 1e-12 * (1.0 + std::abs(hi));
        }
        const double ext = std::max(hi - lo, 1e-300);
        g.nc[a] = std::max(1, static_cast<int>(std::floor(ext / r_cut)));
        g.lo[a] = lo;
        g.h[a] = ext / g.nc[a];
    }
    // Bound the cell count for dilute open systems (a particle far away must not allocate
    // a huge grid): coarsen open axes first, then all.
    const double max_cells = std::max<double>(1024.0, 4.0 * n);
    while (static_cast<double>(g.nc[0]) * g.nc[1] * g.nc[2] > max_cells) {
        int worst = 0;
        for (int a = 1; a < 3; ++a)
            if (g.nc[a] > g.nc[worst]) worst = a;
        const double ext = g.h[worst] * g.nc[worst];
        g.nc[worst] = std::max(1, g.nc[worst] / 2);
        g.h[worst] = ext / g.nc[worst];
    }
    return g;
}

// Append the cell-x indices covering [x - r, x + r] (periodic wrap) to `out`.
inline void x_range(const Grid& g, double x, double r, int* out, int& m) {
    const int a = static_cast<int>(std::floor((x - r - g.lo[0]) / g.h[0]));
    const int b = static_cast<int>(std::floor((x + r - g.lo[0]) / g.h[0]));
    for (int c = a; c <= b; ++c) {
        int cc = c;
        if (g.periodic[0]) {
            cc %= g.nc[0];
            if (cc < 0) cc += g.nc[0];
        } else if (cc < 0 || cc >= g.nc[0]) {
            continue;
        }
        out[m++] = cc;
    }
}

// Particles binned by cell: a counting sort, serial and stable (ascending particle index),
// members of cell c at members[start[c] .. start[c + 1]).
struct CellBins {
    std::vector<Index> start, members;
};

CellBins bin_particles(const Particles& p, const Grid& g) {
    const Index n = p.size();
    const int n_cells = g.nc[0] * g.nc[1] * g.nc[2];
    std::vector<int> cell_of(n);
    CellBins b{std::vector<Index>(n_cells + 1, 0), std::vector<Index>(n)};
    for (Index k = 0; k < n; ++k) {
        const int c = g.flat(g.cell_coord(p.x[3 * k], 0), g.cell_coord(p.x[3 * k + 1], 1),
                             g.cell_coord(p.x[3 * k + 2], 2));
        cell_of[k] = c;
        ++b.start[c + 1];
    }
    for (int c = 0; c < n_cells; ++c) b.start[c + 1] += b.start[c];
    std::vector<Index> fill(b.start.begin(), b.start.end() - 1);
    for (Index k = 0; k < n; ++k) b.members[fill[cell_of[k]]++] = k;
    return b;
}

// The cells a particle at xi can have neighbours in: the 27-cell stencil, wrapped on periodic
// axes; across the Lees-Edwards y boundary the image row is shifted by the shear offset in x
// and its x range found from the shifted position. Sorted, each cell once.
void stencil_cells(const Grid& g, const Box& box, const Vec3& xi, double r_cut, bool le,
                   std::vector<int>& cells) {
    const int cx = g.cell_coord(xi[0], 0), cy = g.cell_coord(xi[1], 1), cz = g.cell_coord(xi[2], 2);
    cells.clear();
    for (int dz = -1; dz <= 1; ++dz) {
        int z = cz + dz;
        if (g.periodic[2]) z = (z + g.nc[2]) % g.nc[2];
        else if (z < 0 || z >= g.nc[2]) continue;
        for (int dy = -1; dy <= 1; ++dy) {
            int y = cy + dy;
            double shift = 0.0;
            if (g.periodic[1]) {
                if (y < 0) {
                    y += g.nc[1];
                    shift = -box.shear_offset;
                } else if (y >= g.nc[1]) {
                    y -= g.nc[1];
                    shift = box.shear_offset;
                }
            } else if (y < 0 || y >= g.nc[1]) {
                continue;
            }
            int xs[8];
            int m = 0;
            if (le && shift != 0.0) {
                // images across y are displaced by `shift` in x
                x_range(g, xi[0] - shift, r_cut, xs, m);
            } else {
                for (int dx = -1; dx <= 1; ++dx) {
                    int x = cx + dx;
                    if (g.periodic[0]) x = (x + g.nc[0]) % g.nc[0];
                    else if (x < 0 || x >= g.nc[0]) continue;
                    xs[m++] = x;
                }
            }
            for (int q = 0; q < m; ++q) cells.push_back(g.flat(xs[q], y, z));
        }
    }
    std::sort(cells.begin(), cells.end());
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
}

// History transfer by (i, j) key: each field's new rows take the old rows of the same pair
// (a merge of the sorted old and new rows of each particle); new pairs start at 0.
void transfer_fields(const NeighborList& nl, const std::vector<Index>& old_offsets,
                     const std::vector<Index>& old_j,
                     const std::vector<std::vector<double>>& old_data,
                     const std::vector<PairField>& fields) {
    const Index n = static_cast<Index>(nl.offsets.size()) - 1;
    const Index n_old = old_offsets.empty() ? 0 : static_cast<Index>(old_offsets.size()) - 1;
    for (std::size_t f = 0; f < fields.size(); ++f) {
        const int w = fields[f].width;
        std::vector<double>& nd = *fields[f].data;
        const std::vector<double>& od = old_data[f];
        nd.assign(static_cast<std::size_t>(nl.j.size()) * w, 0.0);
        if (od.empty() || n_old == 0) continue;
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
        for (Index k = 0; k < std::min(n, n_old); ++k) {
            Index a = old_offsets[k];
            const Index a_end = old_offsets[k + 1];
            for (Index q = nl.offsets[k]; q < nl.offsets[k + 1] && a < a_end; ++q) {
                while (a < a_end && old_j[a] < nl.j[q]) ++a;
                if (a < a_end && old_j[a] == nl.j[q])
                    for (int c = 0; c < w; ++c) nd[q * w + c] = od[a * w + c];
            }
        }
    }
}

}  // namespace

// The half list (j > i) in CSR rows, built in parallel per contiguous particle range and
// concatenated in thread order (a pure function of the state: any thread count gives the same
// list); the fields carried across by pair key; the transpose; the displacement record reset.
void NeighborList::build(const Particles& p, const Box& box, const std::vector<PairField>& fields) {
    const Index n = p.size();
    double r_max = 0.0;
    for (Index k = 0; k < n; ++k) r_max = std::max(r_max, p.radius[k]);
    const double r_cut = 2.0 * r_max + skin;
    r_cut_max = r_cut;
    const Grid g = make_grid(p, box, r_cut);
    const CellBins bins = bin_particles(p, g);

    // Old list, kept for the history transfer.
    std::vector<Index> old_offsets, old_j;
    old_offsets.swap(offsets);
    old_j.swap(j);
    std::vector<std::vector<double>> old_data(fields.size());
    for (std::size_t f = 0; f < fields.size(); ++f) old_data[f].swap(*fields[f].data);

    offsets.assign(n + 1, 0);
    const int n_threads = parallel::max_threads();
    std::vector<std::vector<Index>> js(n_threads);
    const bool le = box.periodic[1] && box.sheared();
    const Box::Image im = box.image();

#pragma omp parallel num_threads(n_threads) if (n >= parallel::kParallelMin)
    {
        const int t = parallel::thread_id();
        const int nt = parallel::team_size();
        const Index begin = static_cast<Index>((static_cast<std::int64_t>(n) * t) / nt);
        const Index end = static_cast<Index>((static_cast<std::int64_t>(n) * (t + 1)) / nt);
        std::vector<Index>& out = js[t];
        std::vector<int> cells;
        cells.reserve(64);
        std::vector<Index> row;
        for (Index i = begin; i < end; ++i) {
            const Vec3 xi = row3(p.x.data(), i);
            stencil_cells(g, box, xi, r_cut, le, cells);
            row.clear();
            const double ri = p.radius[i];
            for (const int c : cells) {
                for (Index q = bins.start[c]; q < bins.start[c + 1]; ++q) {
                    const Index jj = bins.members[q];
                    if (jj <= i) continue;
                    Vec3 d = xi - row3(p.x.data(), jj);
                    im.apply(d);
                    const double rc = ri + p.radius[jj] + skin;
                    if (d.squaredNorm() < rc * rc) row.push_back(jj);
                }
            }
            std::sort(row.begin(), row.end());
            offsets[i + 1] = static_cast<Index>(row.size());
            out.insert(out.end(), row.begin(), row.end());
        }
    }
    for (Index k = 0; k < n; ++k) offsets[k + 1] += offsets[k];
    j.resize(offsets[n]);
    {
        Index pos = 0;
        for (int t = 0; t < n_threads; ++t) {
            std::copy(js[t].begin(), js[t].end(), j.begin() + pos);
            pos += static_cast<Index>(js[t].size());
        }
    }
    i.resize(j.size());
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k)
        for (Index q = offsets[k]; q < offsets[k + 1]; ++q) i[q] = k;

    transfer_fields(*this, old_offsets, old_j, old_data, fields);
    build_transpose(n);
    disp.assign(3 * static_cast<std::size_t>(n), 0.0);
    max_disp2 = 0.0;
    time_since_build = 0.0;
    dirty = false;
    ++n_builds;
}

void NeighborList::renumber(const std::vector<Index>& new_index,
                            const std::vector<PairField>& fields) {
    const Index n = static_cast<Index>(new_index.size());
    // disp: only while it belongs to these particles (a list built before particles were
    // added is dirty: the next build resets it)
    if (disp.size() == 3 * static_cast<std::size_t>(n)) {
        std::vector<double> d(disp.size());
        for (Index k = 0; k < n; ++k)
            for (int c = 0; c < 3; ++c) d[3 * new_index[k] + c] = disp[3 * k + c];
        disp.swap(d);
    }
    if (offsets.empty()) return;  // never built: nothing to carry
    const Index np = n_pairs();
    // new ends of every pair, (min, max); reversed when the new i is the old j
    std::vector<Index> ni(np), nj(np);
    std::vector<char> flip(np);
    std::vector<Index> count(n + 1, 0);
    for (Index q = 0; q < np; ++q) {
        const Index a = new_index[i[q]], b = new_index[j[q]];
        flip[q] = a > b;
        ni[q] = flip[q] ? b : a;
        nj[q] = flip[q] ? a : b;
        ++count[ni[q] + 1];
    }
    for (Index k = 0; k < n; ++k) count[k + 1] += count[k];
    // src[t]: the old pair placed at new position t (counting sort by row, then by j)
    std::vector<Index> src(np);
    {
        std::vector<Index> fill(count.begin(), count.end() - 1);
        for (Index q = 0; q < np; ++q) src[fill[ni[q]]++] = q;
    }
#pragma omp parallel for schedule(static) if (n >= parallel::kParallelMin)
    for (Index k = 0; k < n; ++k)
        std::sort(src.begin() + count[k], src.begin() + count[k + 1],
                  [&](Index a, Index b) { return nj[a] < nj[b]; });
    for (const PairField& f : fields) {
        const int w = f.width;
        const std::vector<double>& od = *f.data;
        std::vector<double> nd(od.size());
        for (Index t = 0; t < np; ++t) {
            const Index q = src[t];
            const bool neg = f.odd && flip[q];
            for (int c = 0; c < w; ++c) nd[t * w + c] = neg ? -od[q * w + c] : od[q * w + c];
        }
        f.data->swap(nd);
    }
    std::vector<Index> new_j(np);
    for (Index t = 0; t < np; ++t) new_j[t] = nj[src[t]];
    j.swap(new_j);
    offsets.swap(count);
    for (Index k = 0; k < n; ++k)
        for (Index q = offsets[k]; q < offsets[k + 1]; ++q) i[q] = k;
    build_transpose(n);
}

namespace {
// Interleave the low 21 bits of three cell coordinates (Morton / Z-order key).
std::uint64_t spread3(std::uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
}
}  // namespace

std::vector<Index> spatial_order(const Particles& p, const Box& box, double skin,
                                 const std::vector<Index>& visit) {
    const Index n = p.size();
    double r_max = 0.0;
    for (Index k = 0; k < n; ++k) r_max = std::max(r_max, p.radius[k]);
    const Grid g = make_grid(p, box, 2.0 * r_max + skin);
    const int n_cells = g.nc[0] * g.nc[1] * g.nc[2];
    // rank of every cell along the Morton curve
    std::vector<std::pair<std::uint64_t, int>> key(n_cells);
    for (int cz = 0; cz < g.nc[2]; ++cz)
        for (int cy = 0; cy < g.nc[1]; ++cy)
            for (int cx = 0; cx < g.nc[0]; ++cx) {
                const int c = g.flat(cx, cy, cz);
                key[c] = {spread3(cx) | spread3(cy) << 1 | spread3(cz) << 2, c};
            }
    std::sort(key.begin(), key.end());
    std::vector<Index> rank(n_cells);
    for (int r = 0; r < n_cells; ++r) rank[key[r].second] = r;
    // counting sort of the particles by cell rank, stable in the visiting order
    std::vector<Index> cell_of(n), start(n_cells + 1, 0);
    for (Index k = 0; k < n; ++k) {
        cell_of[k] = rank[g.flat(g.cell_coord(p.x[3 * k], 0), g.cell_coord(p.x[3 * k + 1], 1),
                                 g.cell_coord(p.x[3 * k + 2], 2))];
        ++start[cell_of[k] + 1];
    }
    for (int c = 0; c < n_cells; ++c) start[c + 1] += start[c];
    std::vector<Index> out(n);
    for (const Index k : visit) out[start[cell_of[k]]++] = k;
    return out;
}

void NeighborList::build_transpose(Index n) {
    t_offsets.assign(n + 1, 0);
    for (const Index jj : j) ++t_offsets[jj + 1];
    for (Index k = 0; k < n; ++k) t_offsets[k + 1] += t_offsets[k];
    t_pairs.resize(j.size());
    std::vector<Index> fill(t_offsets.begin(), t_offsets.end() - 1);
    for (Index q = 0; q < static_cast<Index>(j.size()); ++q) t_pairs[fill[j[q]]++] = q;
}

bool NeighborList::needs_rebuild(const Box& box) const {
    if (dirty) return true;
    const double shear = std::abs(box.shear_rate) * r_cut_max * time_since_build;
    return 2.0 * std::sqrt(max_disp2) + shear >= skin;
}

}  // namespace mcdem
