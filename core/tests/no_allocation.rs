//! A law's step allocates nothing once the law is made: every buffer a step needs is the
//! law's (or its thread's) from the first trials on. Counted by this binary's own global
//! allocator, on this thread only, over trials that include the lifted law's model
//! comparisons (trials 1–8 and every 16th).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use ilc_core::law::build;
use ilc_core::law::grammar::{nliic, preset};
use ilc_core::plant::TransferFunction;
use ilc_core::reference::chirp;

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

fn count() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations made on this thread while `f` runs.
fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn no_law_allocates_in_a_step_after_its_first_trials() {
    let n = 500;
    let reference = chirp(1.0, 0.0, 100.0, n, 1e-3);
    let plant = TransferFunction::linear_motor();
    for spec in [
        preset("mfiic").unwrap(),
        nliic(0.3),
        preset("ag-mfiic").unwrap(),
        preset("ag-frf").unwrap(),
        preset("ag-lifted").unwrap(),
    ] {
        let mut law = build(&spec, &reference).unwrap();
        let mut u = reference.clone();
        let mut y = vec![0.0; n];
        let mut u_next = vec![0.0; n];
        // One trial; returns the allocations of the law's step alone.
        let mut trial = |law: &mut dyn ilc_core::law::Law, i: u64, u: &mut Vec<f64>| {
            plant.simulate(u, &mut y);
            // Some output noise, so that every shrinkage and noise estimate is exercised.
            for (t, y) in y.iter_mut().enumerate() {
                *y += 0.01 * ((t as f64 * 0.37 + i as f64 * 1.3).sin());
            }
            let made = allocations_in(|| {
                law.step(&y, i, &mut u_next).unwrap();
            });
            u.copy_from_slice(&u_next);
            made
        };
        for i in 1..=3 {
            trial(law.as_mut(), i, &mut u);
        }
        let made: usize = (4..=40).map(|i| trial(law.as_mut(), i, &mut u)).sum();
        assert_eq!(made, 0, "{} allocated {made} times in 37 steps", law.name());
        assert!(u.iter().all(|v| v.is_finite()), "{}", law.name());
    }
}
