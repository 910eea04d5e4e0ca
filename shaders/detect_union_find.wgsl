// The union-find forest over run slots, shared by kernels 2 and 3 (merge
// and roots), which both bind it read-write at binding 3: each slot's
// parent, a root being its own parent.

@group(0) @binding(3) var<storage, read_write> parent: array<atomic<u32>>;

fn find_root(slot: u32) -> u32 {
    var node = slot;
    loop {
        let up = atomicLoad(&parent[node]);
        if up == node {
            break;
        }
        node = up;
    }
    return node;
}
