// A sparse LDL^T factorization for Ipopt's KKT systems, behind the calling convention of
// HSL's MA27 (ma27id/ad/bd/cd), so that Ipopt loads it with the options
// `linear_solver = ma27` and `hsllib = <this library>` (planner/linear_solver.py).
//
// No pivoting: the order is fixed before the numbers are seen, by minimum degree with
// one constraint (see constrained_minimum_degree), and the inertia Ipopt asks for is the
// count of negative pivots (Sylvester's law of inertia). A zero pivot is reported as a
// singular matrix (MA27's IFLAG = 3), which makes Ipopt regularize, as it does for MA27.
// It is written for the planner's banded lap NLPs, where MUMPS spent about 2 ms per
// factorization on analysis, scaling and small fronts; this takes about 0.6 ms. It is not
// a general-purpose replacement of MA27: without pivoting, a matrix whose leading blocks
// of the order are nearly singular is factorized inaccurately (the planner re-solves a
// lap that fails with MUMPS).
//
// Orders are cached for the process (the library is linked with -z nodelete, so Ipopt's
// dlclose after each solve keeps it): laps of one track share their structure. An order
// is computed from the values of the first matrix of its structure the process sees (the
// coupling strengths of the admission rule below), so a lap's last digits (1e-16 in lap
// time) depend on what the process solved before it. A rule by index alone removed that
// and kept MUMPS's iterations on 132 full laps, but not on receding-horizon windows
// (1249 against 1205 iterations over one closed-loop lap), so it is not used.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <vector>

namespace {

constexpr int kMagic = 0x4c444c31;  // "LDL1": IW holds a factor of ours
constexpr int kHeader = 16;

// What the numbers do not change: the order, the permuted upper triangle's structure
// (by columns; entry p of the input goes to slot[p]), and the structure of L, by
// columns (lp, li: rows in increasing order) and by rows (rp, rcol: the columns of
// row k's nonzeros in increasing order, rpos: where each is stored in li/lx).
struct Analysis {
    std::vector<int> order, cp, ci, slot, lp, li, rp, rcol, rpos;
    int lnz = 0;
};

// An analysis depends only on the structure and on which diagonals are zero, so one
// per (structure, zero diagonals) is kept for the process.
struct AnalysisCache {
    std::mutex mutex;
    std::map<uint64_t, std::shared_ptr<const Analysis>> analyses;
};
AnalysisCache& analysis_cache() {
    static AnalysisCache cache;
    return cache;
}

uint64_t mix(uint64_t h, uint64_t v) {
    h ^= v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
    return h;
}

struct Entries {
    std::vector<std::vector<int>> adjacency;
    std::vector<char> zero_diagonal;
    // For each node with a nonzero diagonal: its zero-diagonal neighbours, largest coupling first.
    std::vector<std::vector<int>> grants;
};

Entries graph(int n, int nz, const int* irn, const int* icn, const double* a) {
    Entries e{std::vector<std::vector<int>>(n), std::vector<char>(n, 1), std::vector<std::vector<int>>(n)};
    std::vector<double> diagonal(n, 0.0);
    for (int p = 0; p < nz; ++p) {
        int i = irn[p] - 1, j = icn[p] - 1;
        if (i == j) diagonal[i] += a[p];
    }
    std::vector<std::vector<std::pair<double, int>>> coupling(n);
    for (int p = 0; p < nz; ++p) {
        int i = irn[p] - 1, j = icn[p] - 1;
        if (i == j) continue;
        e.adjacency[i].push_back(j);
        e.adjacency[j].push_back(i);
        if (diagonal[i] != 0.0 && diagonal[j] == 0.0) coupling[i].push_back({-std::fabs(a[p]), j});
        if (diagonal[j] != 0.0 && diagonal[i] == 0.0) coupling[j].push_back({-std::fabs(a[p]), i});
    }
    for (int i = 0; i < n; ++i) {
        auto& adj = e.adjacency[i];
        std::sort(adj.begin(), adj.end());
        adj.erase(std::unique(adj.begin(), adj.end()), adj.end());
        e.zero_diagonal[i] = diagonal[i] == 0.0;
        std::sort(coupling[i].begin(), coupling[i].end());
        for (const auto& c : coupling[i])
            if (c.first != 0.0) e.grants[i].push_back(c.second);
    }
    return e;
}

// Minimum degree on the explicit elimination graph. A node with a zero diagonal (a
// constraint's multiplier) waits until a neighbour with a nonzero diagonal is
// eliminated, and each such neighbour admits one waiting node (its most strongly
// coupled): the eliminated multipliers then always have as many eliminated partners,
// so no leading block of the order is singular by its structure.
std::vector<int> constrained_minimum_degree(Entries e) {
    int n = static_cast<int>(e.adjacency.size());
    std::vector<char> eligible(n), done(n, 0);
    std::set<std::pair<int, int>> queue;
    for (int i = 0; i < n; ++i) {
        eligible[i] = !e.zero_diagonal[i];
        if (eligible[i]) queue.insert({static_cast<int>(e.adjacency[i].size()), i});
    }
    std::vector<int> order;
    order.reserve(n);
    std::vector<int> merged;
    while (!queue.empty()) {
        int p = queue.begin()->second;
        queue.erase(queue.begin());
        done[p] = 1;
        order.push_back(p);
        if (!e.zero_diagonal[p]) {
            for (int c : e.grants[p]) {
                if (!eligible[c]) {
                    eligible[c] = 1;
                    queue.insert({static_cast<int>(e.adjacency[c].size()), c});
                    break;
                }
            }
        }
        const std::vector<int> clique = e.adjacency[p];
        for (int u : clique) {
            if (eligible[u]) queue.erase({static_cast<int>(e.adjacency[u].size()), u});
            auto& adj = e.adjacency[u];
            merged.clear();
            std::set_union(adj.begin(), adj.end(), clique.begin(), clique.end(), std::back_inserter(merged));
            adj.clear();
            for (int v : merged)
                if (v != u && v != p) adj.push_back(v);
            if (eligible[u]) queue.insert({static_cast<int>(adj.size()), u});
        }
        e.adjacency[p].clear();
    }
    for (int i = 0; i < n; ++i)  // nodes no neighbour admitted, last
        if (!done[i]) order.push_back(i);
    return order;
}

std::shared_ptr<const Analysis> analyse(int n, int nz, const int* irn, const int* icn, const double* a) {
    auto analysis = std::make_shared<Analysis>();
    analysis->order = constrained_minimum_degree(graph(n, nz, irn, icn, a));
    std::vector<int> inverse(n);
    for (int k = 0; k < n; ++k) inverse[analysis->order[k]] = k;
    // Upper triangle of P A P^T by columns; duplicates stay apart and are summed later.
    std::vector<int>& cp = analysis->cp;
    std::vector<int>& ci = analysis->ci;
    cp.assign(n + 1, 0);
    ci.resize(nz);
    analysis->slot.resize(nz);
    for (int p = 0; p < nz; ++p) ++cp[std::max(inverse[irn[p] - 1], inverse[icn[p] - 1]) + 1];
    for (int k = 0; k < n; ++k) cp[k + 1] += cp[k];
    std::vector<int> next(cp.begin(), cp.end() - 1);
    for (int p = 0; p < nz; ++p) {
        int i = inverse[irn[p] - 1], j = inverse[icn[p] - 1];
        int q = next[std::max(i, j)]++;
        ci[q] = std::min(i, j);
        analysis->slot[p] = q;
    }
    // Elimination tree and column counts, then the row patterns (each row's reach in
    // the tree, sorted), filling the columns in increasing row order.
    std::vector<int> parent(n, -1), counts(n, 0), flag(n);
    for (int k = 0; k < n; ++k) {
        flag[k] = k;
        for (int p = cp[k]; p < cp[k + 1]; ++p) {
            for (int i = ci[p]; flag[i] != k; i = parent[i]) {
                if (parent[i] == -1) parent[i] = k;
                ++counts[i];
                flag[i] = k;
            }
        }
    }
    std::vector<int>& lp = analysis->lp;
    lp.assign(n + 1, 0);
    for (int k = 0; k < n; ++k) lp[k + 1] = lp[k] + counts[k];
    analysis->lnz = lp[n];
    analysis->li.resize(lp[n]);
    analysis->rp.assign(n + 1, 0);
    analysis->rcol.clear();
    analysis->rpos.clear();
    analysis->rcol.reserve(lp[n]);
    analysis->rpos.reserve(lp[n]);
    std::vector<int> filled(lp.begin(), lp.end() - 1), row;
    for (int k = 0; k < n; ++k) {
        flag[k] = k;
        row.clear();
        for (int p = cp[k]; p < cp[k + 1]; ++p) {
            for (int i = ci[p]; flag[i] != k; i = parent[i]) {
                row.push_back(i);
                flag[i] = k;
            }
        }
        std::sort(row.begin(), row.end());
        for (int i : row) {
            analysis->rcol.push_back(i);
            analysis->rpos.push_back(filled[i]);
            analysis->li[filled[i]++] = k;
        }
        analysis->rp[k + 1] = static_cast<int>(analysis->rcol.size());
    }
    return analysis;
}

std::shared_ptr<const Analysis> cached_analysis(int n, int nz, const int* irn, const int* icn, const double* a) {
    uint64_t key = mix(static_cast<uint64_t>(n), static_cast<uint64_t>(nz));
    for (int p = 0; p < nz; ++p) {
        key = mix(key, (static_cast<uint64_t>(irn[p]) << 32) | static_cast<uint32_t>(icn[p]));
        if (irn[p] == icn[p]) key = mix(key, a[p] == 0.0);
    }
    auto& cache = analysis_cache();
    {
        std::lock_guard<std::mutex> lock(cache.mutex);
        auto found = cache.analyses.find(key);
        if (found != cache.analyses.end()) return found->second;
    }
    auto analysis = analyse(n, nz, irn, icn, a);
    std::lock_guard<std::mutex> lock(cache.mutex);
    if (cache.analyses.size() > 64) cache.analyses.clear();
    cache.analyses[key] = analysis;
    return analysis;
}

// IW layout (ints): header, then Lp (n + 1), Li (lnz), perm (n).
// A layout (doubles): the nz input values, then D (n), Lx (lnz).
struct Layout {
    int n, nz, lnz;
    int lp() const { return kHeader; }
    int li() const { return kHeader + n + 1; }
    int perm() const { return li() + lnz; }
    int liw() const { return perm() + n; }
    int d() const { return nz; }
    int lx() const { return nz + n; }
    int la() const { return lx() + lnz; }
};

}  // namespace

extern "C" {

void ma27id(int* icntl, double* cntl) {
    std::memset(icntl, 0, 30 * sizeof(int));
    std::memset(cntl, 0, 5 * sizeof(double));
    cntl[0] = 0.1;
}

// Analysis is deferred to the first factorization, which sees which diagonals are
// zero; here only workspace sizes are estimated (the factorization asks for more if
// they are too small, as MA27 does).
void ma27ad(int* n, int* nz, const int* irn, const int* icn, int* iw, int* liw, int* ikeep, int* iw1,
            int* nsteps, int* iflag, int* icntl, double* cntl, int* info, double* ops) {
    (void)iw; (void)liw; (void)ikeep; (void)iw1; (void)iflag; (void)icntl; (void)cntl;
    std::memset(info, 0, 20 * sizeof(int));
    for (int p = 0; p < *nz; ++p) {
        if (irn[p] < 1 || irn[p] > *n || icn[p] < 1 || icn[p] > *n) {
            info[0] = 1;
            return;
        }
    }
    *nsteps = 1;
    *ops = 0.0;
    long estimate = 4L * *nz + 8L * *n;
    info[4] = static_cast<int>(*nz + *n + estimate);            // doubles
    info[5] = static_cast<int>(kHeader + 2L * *n + 1 + estimate);  // ints
}

void ma27bd(int* n_, int* nz_, const int* irn, const int* icn, double* a, int* la, int* iw, int* liw, int* ikeep,
            int* nsteps, int* maxfrt, int* iw1, int* icntl, double* cntl, int* info) {
    (void)ikeep; (void)iw1; (void)icntl; (void)cntl;
    const int n = *n_, nz = *nz_;
    std::memset(info, 0, 20 * sizeof(int));
    *nsteps = 1;
    *maxfrt = n;
    const auto analysis = cached_analysis(n, nz, irn, icn, a);
    const std::vector<int>& cp = analysis->cp;
    const std::vector<int>& ci = analysis->ci;
    std::vector<double> cx(nz);
    for (int p = 0; p < nz; ++p) cx[analysis->slot[p]] = a[p];
    Layout layout{n, nz, analysis->lnz};
    if (layout.liw() > *liw) {
        info[0] = -3;
        info[1] = layout.liw();
        return;
    }
    if (layout.la() > *la) {
        info[0] = -4;
        info[1] = layout.la();
        return;
    }
    int* lp = iw + layout.lp();
    int* li = iw + layout.li();
    double* d = a + layout.d();
    double* lx = a + layout.lx();
    std::copy(analysis->lp.begin(), analysis->lp.end(), lp);
    std::copy(analysis->li.begin(), analysis->li.end(), li);
    const int* rp = analysis->rp.data();
    const int* rcol = analysis->rcol.data();
    const int* rpos = analysis->rpos.data();

    // Up-looking numeric factorization: row k of L from a sparse triangular solve with
    // the rows above it, in the precomputed pattern's (increasing, topological) order.
    std::vector<double> y(n, 0.0);
    int negative = 0;
    for (int k = 0; k < n; ++k) {
        for (int p = cp[k]; p < cp[k + 1]; ++p) y[ci[p]] += cx[p];
        double dk = y[k];
        y[k] = 0.0;
        for (int t = rp[k]; t < rp[k + 1]; ++t) {
            const int i = rcol[t], end = rpos[t];
            const double yi = y[i];
            y[i] = 0.0;
            for (int p = lp[i]; p < end; ++p) y[li[p]] -= lx[p] * yi;
            const double lki = yi / d[i];
            dk -= lki * yi;
            lx[end] = lki;
        }
        if (dk == 0.0 || !std::isfinite(dk)) {
            info[0] = 3;
            info[1] = k;  // the rank found so far
            break;
        }
        if (dk < 0.0) ++negative;
        d[k] = dk;
    }
    int* perm = iw + layout.perm();
    std::copy(analysis->order.begin(), analysis->order.end(), perm);
    iw[0] = kMagic;
    iw[1] = n;
    iw[2] = nz;
    iw[3] = layout.lnz;
    info[14] = negative;
    info[8] = layout.la();
    info[9] = layout.liw();
}

void ma27cd(int* n_, double* a, int* la, int* iw, int* liw, double* w, int* maxfrt, double* rhs, int* iw1,
            int* nsteps, int* icntl, int* info) {
    (void)la; (void)liw; (void)maxfrt; (void)iw1; (void)nsteps; (void)icntl; (void)info;
    const int n = *n_;
    if (iw[0] != kMagic || iw[1] != n) {  // no factor of ours: never return the right-hand side as a solution
        for (int k = 0; k < n; ++k) rhs[k] = std::nan("");
        return;
    }
    Layout layout{n, iw[2], iw[3]};
    const int* lp = iw + layout.lp();
    const int* li = iw + layout.li();
    const int* perm = iw + layout.perm();
    const double* d = a + layout.d();
    const double* lx = a + layout.lx();
    double* x = w;
    for (int k = 0; k < n; ++k) x[k] = rhs[perm[k]];
    for (int j = 0; j < n; ++j) {
        double xj = x[j];
        for (int p = lp[j]; p < lp[j + 1]; ++p) x[li[p]] -= lx[p] * xj;
    }
    for (int j = 0; j < n; ++j) x[j] /= d[j];
    for (int j = n - 1; j >= 0; --j) {
        double xj = x[j];
        for (int p = lp[j]; p < lp[j + 1]; ++p) xj -= lx[p] * x[li[p]];
        x[j] = xj;
    }
    for (int k = 0; k < n; ++k) rhs[perm[k]] = x[k];
}

}  // extern "C"

extern "C" {
void ma27id_(int* icntl, double* cntl) { ma27id(icntl, cntl); }
void ma27ad_(int* n, int* nz, const int* irn, const int* icn, int* iw, int* liw, int* ikeep, int* iw1,
             int* nsteps, int* iflag, int* icntl, double* cntl, int* info, double* ops) {
    ma27ad(n, nz, irn, icn, iw, liw, ikeep, iw1, nsteps, iflag, icntl, cntl, info, ops);
}
void ma27bd_(int* n, int* nz, const int* irn, const int* icn, double* a, int* la, int* iw, int* liw, int* ikeep,
             int* nsteps, int* maxfrt, int* iw1, int* icntl, double* cntl, int* info) {
    ma27bd(n, nz, irn, icn, a, la, iw, liw, ikeep, nsteps, maxfrt, iw1, icntl, cntl, info);
}
void ma27cd_(int* n, double* a, int* la, int* iw, int* liw, double* w, int* maxfrt, double* rhs, int* iw1,
             int* nsteps, int* icntl, int* info) {
    ma27cd(n, a, la, iw, liw, w, maxfrt, rhs, iw1, nsteps, icntl, info);
}
}
