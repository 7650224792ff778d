//! The hierarchy above suggested regions: the clustering's last merges, which join the parts of
//! the face that move most apart (the upper face and the jaw's, typically), each a node with two
//! thirds of its regions' components, under one root with its children's.

use crate::layout::{Components, Node, Region};

use super::regions::Clustering;

/// The nodes above `regions` (each region's markers as indices into the take, in the order of
/// `names`): the clustering's two last groups as nodes of the regions in each, when each holds
/// two regions or more, under a root `face`; regions alone in their group go straight under the
/// root. Fewer than three regions have the root alone.
pub fn nodes(clustering: &Clustering, regions: &[Region], markers: &[Vec<usize>]) -> Vec<Node> {
    let count = |names: &[String]| -> usize {
        names
            .iter()
            .filter_map(|n| regions.iter().find(|r| &r.name == n))
            .map(|r| match r.components {
                Components::Count(k) => k,
                Components::Variance(_) => 3,
            })
            .sum()
    };
    let all: Vec<String> = regions.iter().map(|r| r.name.clone()).collect();
    if regions.len() < 3 {
        return vec![Node { name: "face".into(), components: Components::Count(count(&all)), children: all }];
    }
    let groups = clustering.cut(2);
    let group_of = |m: &[usize]| groups.iter().position(|g| m.iter().all(|x| g.contains(x)));
    let mut nodes = Vec::new();
    let mut root = Vec::new();
    for (k, _) in groups.iter().enumerate() {
        let members: Vec<String> =
            regions.iter().zip(markers).filter(|(_, m)| group_of(m) == Some(k)).map(|(r, _)| r.name.clone()).collect();
        match members.len() {
            0 => {}
            1 => root.extend(members),
            _ => {
                let name = format!("group_{}", nodes.len() + 1);
                let components = (2 * count(&members)).div_ceil(3);
                root.push(name.clone());
                nodes.push(Node { name, children: members, components: Components::Count(components) });
            }
        }
    }
    // A region that straddles the two groups (it cannot, as the cuts nest) still gets a parent.
    root.extend(regions.iter().zip(markers).filter(|(_, m)| group_of(m).is_none()).map(|(r, _)| r.name.clone()));
    let total = nodes.iter().map(|n| if let Components::Count(k) = n.components { k } else { 0 }).sum::<usize>()
        + count(&root.iter().filter(|n| !n.starts_with("group_")).cloned().collect::<Vec<_>>());
    nodes.push(Node { name: "face".into(), children: root, components: Components::Count(total) });
    nodes
}
