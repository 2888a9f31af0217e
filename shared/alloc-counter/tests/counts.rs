use delta_alloc_counter::{CountingAllocator, count_allocations};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[test]
fn counts_allocations_in_the_closure_only() {
    let outside: Vec<u8> = std::iter::repeat_n(1u8, 16).collect();
    let (v, n) = count_allocations(|| {
        let a: Vec<u64> = std::hint::black_box(Vec::with_capacity(10));
        let b = std::hint::black_box(Box::new(5));
        a.capacity() + *b
    });
    assert_eq!(v, 15);
    assert_eq!(n, 2);
    let (_, none) = count_allocations(|| outside.iter().map(|&x| u32::from(x)).sum::<u32>());
    assert_eq!(none, 0);
}
