use delta_alloc_counter::{CountingAllocator, count_allocations};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn counts_allocations_in_the_closure_only() {
    let outside = vec![1u8; 16];
    let (v, n) = count_allocations(|| {
        let a = vec![0u64; 10];
        let b = Box::new(5);
        a.len() + *b
    });
    assert_eq!(v, 15);
    assert_eq!(n, 2);
    let (_, none) = count_allocations(|| outside.iter().map(|&x| u32::from(x)).sum::<u32>());
    assert_eq!(none, 0);
}
