//! The MPC step's hot path: how many heap allocations one step makes once warm.

use control::ltv_mpc::{DiscObstacle, LtvMpc, MpcParams, PushConstraint};
use control::reference::Trajectory;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Heap allocations of one `solve()` of a warm clarabel solver (measured: 1, inside the
/// solver), the floor for a step.
fn clarabel_solve_allocations() -> usize {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::*;
    let p = CscMatrix::from(&[[6., 0.], [0., 4.]]);
    let a = CscMatrix::from(&[[1., -2.], [1., 0.], [0., 1.], [-1., 0.], [0., -1.]]);
    let settings = DefaultSettingsBuilder::default().verbose(false).presolve_enable(false).build().unwrap();
    let cones = [ZeroConeT(1), NonnegativeConeT(4)];
    let mut s = DefaultSolver::new(&p, &[-1., -4.], &a, &[0., 1., 1., 1., 1.], &cones, settings).unwrap();
    s.solve();
    let before = ALLOCS.load(Ordering::Relaxed);
    s.solve();
    ALLOCS.load(Ordering::Relaxed) - before
}

#[test]
fn a_warm_mpc_step_allocates_only_inside_the_solver() {
    let path: Vec<[f64; 2]> = (0..=200).map(|i| [i as f64 * 0.005, 0.0]).collect();
    let traj = Trajectory::along(&path, 0.03, 0.1, 0.1, false);
    let obstacles =
        [DiscObstacle { center: [0.5, 0.2], radius: 0.1 }, DiscObstacle { center: [0.7, -0.2], radius: 0.1 }];
    let push = Some(PushConstraint { r_plus: 0.25, r_minus: -0.25, y_or: 0.0 });
    let mut mpc = LtvMpc::new(MpcParams::default());
    let mut x = [0.0, 0.01, 0.0, 0.0, 0.0];
    for k in 0..5 {
        let out = mpc.step(&x, &traj, k as f64 * 0.1, push, &obstacles);
        x[3] = out.v;
        x[4] = out.omega;
    }
    let before = ALLOCS.load(Ordering::Relaxed);
    let steps = 20;
    for k in 5..5 + steps {
        let out = mpc.step(&x, &traj, k as f64 * 0.1, push, &obstacles);
        x[0] += 0.1 * out.v;
        x[3] = out.v;
        x[4] = out.omega;
    }
    let per_step = (ALLOCS.load(Ordering::Relaxed) - before) as f64 / steps as f64;
    let floor = clarabel_solve_allocations() as f64;
    assert!(per_step <= floor, "{per_step} allocations per step, clarabel's solve alone makes {floor}");
}
