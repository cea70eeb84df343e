//! Consistent normal orientation: a patch frame's normal has no preferred side, so
//! neighbouring normals may point to opposite sides of the surface. Orienting propagates
//! one side from point to point along the spanning tree of the neighbour graph that
//! keeps the most parallel normals together (the maximum spanning tree of `|nᵢ · nⱼ|`,
//! Hoppe et al. 1992), so a flip is decided where neighbouring normals agree most.

use crate::error::Result;
use crate::geometry::PointCloud;
use crate::support::parallel::map_indices;
use nalgebra::Vector3;
use std::collections::BinaryHeap;

/// Neighbours per point in the orientation graph.
pub const ORIENTATION_NEIGHBOURS: usize = 10;

/// Orients `normals` (one per point of `cloud`; zero for "none", left as it is)
/// consistently over each connected part of the `k`-nearest-neighbour graph (made
/// symmetric): in each part, the point highest along `z` (first in index order on ties)
/// keeps the side with `n_z ≥ 0`, and the side propagates along the maximum spanning tree
/// of `|nᵢ · nⱼ|`. On a closed surface whose top point's normal points up, every normal
/// then points outward. Where the neighbours reach across a part thinner than their
/// distance, the two sides can take the same orientation. The result does not depend on
/// the thread count.
///
/// Costs a `k`-nearest-neighbour query per point and `O(n k log n)` for the tree; holds
/// `8 k` bytes per point.
///
/// # Errors
/// [`Error::InvalidParameter`](crate::Error::InvalidParameter) unless there is one
/// normal per point.
pub fn orient_normals(cloud: &PointCloud<f64>, normals: &mut [Vector3<f64>], k: usize) -> Result<()> {
    let n = cloud.n_points();
    if normals.len() != n {
        return Err(crate::error::Error::invalid("normals", normals.len(), "must be one per point"));
    }
    // The symmetric neighbour graph, as adjacency lists in one array.
    let nearest = map_indices(n, |i| {
        let found = cloud.nearest(&cloud.points()[i], k + 1);
        found.into_iter().map(|(j, _)| j as u32).filter(|&j| j as usize != i).collect::<Vec<u32>>()
    });
    let mut degree = vec![0usize; n + 1];
    for (i, list) in nearest.iter().enumerate() {
        degree[i + 1] += list.len();
        for &j in list {
            degree[j as usize + 1] += 1;
        }
    }
    for i in 0..n {
        degree[i + 1] += degree[i];
    }
    let starts = degree;
    let mut filled = starts.clone();
    let mut adjacent = vec![0u32; starts[n]];
    for (i, list) in nearest.iter().enumerate() {
        for &j in list {
            adjacent[filled[i]] = j;
            filled[i] += 1;
            adjacent[filled[j as usize]] = i as u32;
            filled[j as usize] += 1;
        }
    }
    drop(nearest);
    let mut order: Vec<usize> = (0..n).collect();
    let z = |i: usize| cloud.points()[i].z;
    order.sort_by(|&a, &b| z(b).total_cmp(&z(a)).then(a.cmp(&b)));
    let mut reached = vec![false; n];
    // Edges waiting to be taken: (|nᵢ · nⱼ| as ordered bits, then lower index first, from, to).
    let mut heap: BinaryHeap<(u64, std::cmp::Reverse<u32>, u32)> = BinaryHeap::new();
    for seed in order {
        if reached[seed] {
            continue;
        }
        if normals[seed].z < 0.0 {
            normals[seed] = -normals[seed];
        }
        reached[seed] = true;
        let push = |from: usize, heap: &mut BinaryHeap<_>, normals: &[Vector3<f64>], reached: &[bool]| {
            for &to in &adjacent[starts[from]..starts[from + 1]] {
                if !reached[to as usize] {
                    // Non-negative floats order as their bits.
                    let agreement = normals[from].dot(&normals[to as usize]).abs();
                    heap.push((agreement.to_bits(), std::cmp::Reverse(to), from as u32));
                }
            }
        };
        push(seed, &mut heap, normals, &reached);
        while let Some((_, std::cmp::Reverse(to), from)) = heap.pop() {
            let (to, from) = (to as usize, from as usize);
            if reached[to] {
                continue;
            }
            reached[to] = true;
            if normals[from].dot(&normals[to]) < 0.0 {
                normals[to] = -normals[to];
            }
            push(to, &mut heap, normals, &reached);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::support::rng::Rng;
    use nalgebra::Point3;

    #[test]
    fn normals_of_a_sphere_with_random_sides_all_point_outward() {
        let mut rng = Rng::new(3);
        let points: Vec<Point3<f64>> = (0..3000)
            .map(|_| {
                let v = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                Point3::from(v * 2.0)
            })
            .collect();
        let mut normals: Vec<Vector3<f64>> = points
            .iter()
            .map(|p| {
                let n = p.coords.normalize() + 0.1 * Vector3::new(rng.normal(), rng.normal(), rng.normal());
                if rng.uniform() < 0.5 { -n } else { n }.normalize()
            })
            .collect();
        normals[7] = Vector3::zeros();
        let cloud = PointCloud::new(points.clone()).unwrap();
        orient_normals(&cloud, &mut normals, ORIENTATION_NEIGHBOURS).unwrap();
        let inward = points.iter().zip(&normals).filter(|(p, n)| p.coords.dot(n) < 0.0).count();
        assert_eq!(inward, 0);
        assert_eq!(normals[7], Vector3::zeros(), "no normal stays none");
        assert!(orient_normals(&cloud, &mut normals[1..], 10).is_err());
    }

    #[test]
    fn separate_parts_each_take_their_top_side() {
        // Two parallel planes far apart, every normal pointing down.
        let mut points = Vec::new();
        for i in 0..400 {
            let (x, y) = ((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1);
            points.push(Point3::new(x, y, 0.01 * (x * 7.0).sin()));
            points.push(Point3::new(x + 100.0, y, 5.0));
        }
        let mut normals = vec![-Vector3::z(); points.len()];
        let cloud = PointCloud::new(points).unwrap();
        orient_normals(&cloud, &mut normals, 6).unwrap();
        assert!(normals.iter().all(|n| n.z > 0.0));
    }
}
