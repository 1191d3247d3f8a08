//! ZigBee tree addressing (distributed address assignment, Cskip) and tree routing.
//!
//! A parent at depth `d` hands out address blocks of `Cskip(d)` addresses to each of its up to
//! `Rm` router children and single addresses to its up to `Cm − Rm` end devices:
//!
//! ```text
//! Cskip(d) = 1 + Cm·(Lm − d − 1)                               if Rm = 1
//!          = (1 + Cm − Rm − Cm·Rm^(Lm − d − 1)) / (1 − Rm)      otherwise
//! k-th router child  (k = 1..Rm):      A_parent + 1 + (k − 1)·Cskip(d)
//! n-th end device    (n = 1..Cm − Rm): A_parent + Rm·Cskip(d) + n
//! ```
//! (ZigBee 2006 specification, sec. 3.6.1.6). A router at depth `d` with address `A` is an
//! ancestor of `D` exactly when `A < D < A + Cskip(d − 1)`, which is all tree routing needs.
use serde::{Deserialize, Serialize};

use crate::Error;

/// Tree parameters: `Cm` children per parent, `Rm` of them routers, depth at most `Lm`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TreeParams {
    /// Maximum children per parent (Cm).
    pub cm: u32,
    /// Maximum router children per parent (Rm ≤ Cm).
    pub rm: u32,
    /// Maximum depth (Lm).
    pub lm: u32,
}

impl Default for TreeParams {
    /// Cm = 6, Rm = 4, Lm = 3 (Cskip = 31, 7, 1): the specification's worked example.
    fn default() -> Self {
        Self {
            cm: 6,
            rm: 4,
            lm: 3,
        }
    }
}

impl TreeParams {
    /// Checks `1 ≤ Rm ≤ Cm`, `Lm ≥ 1` and that the address space fits 16 bits.
    pub fn validated(self) -> Result<Self, Error> {
        let bad = |name: &str, value: u32, reason| Error::InvalidParameter {
            name: format!("tree.{name}"),
            value: f64::from(value),
            reason,
        };
        if self.cm == 0 {
            return Err(bad("cm", self.cm, "need 1 ≤ Rm ≤ Cm"));
        }
        if self.rm == 0 || self.rm > self.cm {
            return Err(bad("rm", self.rm, "need 1 ≤ Rm ≤ Cm"));
        }
        if self.lm == 0 || self.lm > 15 {
            return Err(bad("lm", self.lm, "need 1 ≤ Lm ≤ 15"));
        }
        // the coordinator's block is 1 + Rm·Cskip(0) + (Cm − Rm) addresses
        let total = 1 + u64::from(self.rm) * self.cskip_u64(0) + u64::from(self.cm - self.rm);
        if total > 0xFFF0 {
            return Err(Error::InvalidParameter {
                name: "tree (addresses it needs)".into(),
                value: total as f64,
                reason: "more than 16 bits of addresses",
            });
        }
        Ok(self)
    }

    fn cskip_u64(&self, d: u32) -> u64 {
        if d + 1 > self.lm {
            return 0;
        }
        let (cm, rm) = (u64::from(self.cm), u64::from(self.rm));
        let e = self.lm - d - 1;
        if rm == 1 {
            1 + cm * u64::from(e)
        } else {
            // (1 + Cm − Rm − Cm·Rm^e) / (1 − Rm) = (Cm·Rm^e + Rm − 1 − Cm) / (Rm − 1)
            (cm * rm.pow(e) + rm - 1 - cm) / (rm - 1)
        }
    }

    /// `Cskip(d)`: the size of the address block a parent at depth `d` gives each router
    /// child (0 at depth `Lm`, where nodes may have no children).
    pub fn cskip(&self, d: u32) -> u16 {
        self.cskip_u64(d) as u16
    }
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The coordinator (address 0).
    Coordinator,
    /// A router (may have children).
    Router,
    /// An end device (a leaf, usually on battery).
    EndDevice,
}

/// One node of the tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreeNode {
    /// Network address.
    pub addr: u16,
    /// Parent's address (`None` for the coordinator).
    pub parent: Option<u16>,
    /// Depth (coordinator 0).
    pub depth: u32,
    /// Role.
    pub role: Role,
    /// Router children handed out so far.
    routers: u32,
    /// End devices handed out so far.
    ends: u32,
}

/// A tree built by joining nodes one at a time, as a ZigBee network forms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    params: TreeParams,
    nodes: Vec<TreeNode>,
}

impl Tree {
    /// A tree holding only the coordinator.
    pub fn new(params: TreeParams) -> Result<Self, Error> {
        Ok(Self {
            params: params.validated()?,
            nodes: vec![TreeNode {
                addr: 0,
                parent: None,
                depth: 0,
                role: Role::Coordinator,
                routers: 0,
                ends: 0,
            }],
        })
    }

    /// Parameters.
    pub fn params(&self) -> TreeParams {
        self.params
    }

    /// Every node, coordinator first, in joining order.
    pub fn nodes(&self) -> &[TreeNode] {
        &self.nodes
    }

    /// The node with this address.
    pub fn node(&self, addr: u16) -> Option<&TreeNode> {
        self.nodes.iter().find(|n| n.addr == addr)
    }

    fn index(&self, addr: u16) -> Result<usize, Error> {
        self.nodes
            .iter()
            .position(|n| n.addr == addr)
            .ok_or_else(|| Error::Unknown {
                what: "node",
                name: format!("{addr:#06x}"),
                by: "tree".into(),
            })
    }

    /// Joins a child of `parent`; its address.
    pub fn join(&mut self, parent: u16, role: Role) -> Result<u16, Error> {
        let i = self.index(parent)?;
        let p = &self.nodes[i];
        let TreeParams { cm, rm, lm } = self.params;
        let full = |what| Error::TreeFull {
            parent,
            depth: p.depth,
            what,
        };
        if p.role == Role::EndDevice || p.depth >= lm {
            return Err(full("child"));
        }
        let skip = u32::from(self.params.cskip(p.depth));
        let addr = match role {
            Role::Router if p.routers < rm && p.depth + 1 < lm => {
                u32::from(p.addr) + 1 + p.routers * skip
            }
            Role::EndDevice if p.ends < cm - rm => u32::from(p.addr) + rm * skip + p.ends + 1,
            Role::Coordinator => return Err(Error::Inconsistent("a tree has one coordinator")),
            Role::Router => return Err(full("router")),
            Role::EndDevice => return Err(full("end device")),
        };
        let depth = p.depth + 1;
        match role {
            Role::Router => self.nodes[i].routers += 1,
            _ => self.nodes[i].ends += 1,
        }
        let addr = addr as u16;
        self.nodes.push(TreeNode {
            addr,
            parent: Some(parent),
            depth,
            role,
            routers: 0,
            ends: 0,
        });
        Ok(addr)
    }

    /// Whether the router `a` (at depth `d`) is an ancestor of `dest` by the address rule.
    pub fn is_ancestor(&self, a: &TreeNode, dest: u16) -> bool {
        match a.role {
            Role::Coordinator => dest != 0,
            Role::EndDevice => false,
            Role::Router => {
                let block = u32::from(self.params.cskip(a.depth - 1));
                let (a, d) = (u32::from(a.addr), u32::from(dest));
                a < d && d < a + block
            }
        }
    }

    /// The next hop from `from` towards `dest` by tree routing: down to the child whose block
    /// holds `dest`, else up to the parent. `None` if `from == dest` or either is unknown.
    pub fn next_hop(&self, from: u16, dest: u16) -> Option<u16> {
        if from == dest {
            return None;
        }
        let f = self.node(from)?;
        self.node(dest)?;
        if self.is_ancestor(f, dest) {
            // an end device child has exactly the destination's address
            let child = self
                .nodes
                .iter()
                .filter(|c| c.parent == Some(from))
                .find(|c| c.addr == dest || self.is_ancestor(c, dest))?;
            Some(child.addr)
        } else {
            f.parent
        }
    }

    /// The nodes from `addr` up to the coordinator (both included).
    pub fn path_to_root(&self, addr: u16) -> Vec<u16> {
        let mut out = Vec::new();
        let mut cur = self.node(addr);
        while let Some(n) = cur {
            out.push(n.addr);
            cur = n.parent.and_then(|p| self.node(p));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cskip_matches_the_specification_example() {
        let p = TreeParams::default();
        assert_eq!(
            (p.cskip(0), p.cskip(1), p.cskip(2), p.cskip(3)),
            (31, 7, 1, 0)
        );
        // Rm = 1 branch: 1 + Cm·(Lm − d − 1)
        let q = TreeParams {
            cm: 3,
            rm: 1,
            lm: 4,
        };
        assert_eq!((q.cskip(0), q.cskip(1), q.cskip(3)), (10, 7, 1));
    }

    #[test]
    fn first_addresses_match_the_formulas() {
        let mut t = Tree::new(TreeParams::default()).unwrap();
        assert_eq!(t.join(0, Role::Router).unwrap(), 1);
        assert_eq!(t.join(0, Role::Router).unwrap(), 32);
        assert_eq!(t.join(0, Role::EndDevice).unwrap(), 4 * 31 + 1);
        assert_eq!(t.join(32, Role::Router).unwrap(), 33);
        assert_eq!(t.join(32, Role::EndDevice).unwrap(), 32 + 4 * 7 + 1);
        assert_eq!(t.join(33, Role::EndDevice).unwrap(), 33 + 4 + 1);
        assert!(matches!(
            t.join(0, Role::Coordinator),
            Err(Error::Inconsistent(_))
        ));
        // end devices have no children
        assert!(matches!(
            t.join(125, Role::EndDevice),
            Err(Error::TreeFull {
                parent: 125,
                what: "child",
                ..
            })
        ));
        assert!(matches!(
            t.join(999, Role::Router),
            Err(Error::Unknown { what: "node", .. })
        ));
    }

    /// Fills trees completely: every address is unique, inside its parent's block, and tree
    /// routing from the coordinator reaches every node along its parent chain.
    #[test]
    fn full_trees_route_along_parent_chains() {
        for params in [
            TreeParams::default(),
            TreeParams {
                cm: 4,
                rm: 1,
                lm: 4,
            },
            TreeParams {
                cm: 5,
                rm: 3,
                lm: 4,
            },
        ] {
            let mut t = Tree::new(params).unwrap();
            let mut frontier = vec![0u16];
            while let Some(p) = frontier.pop() {
                while let Ok(a) = t.join(p, Role::Router) {
                    frontier.push(a);
                }
                while t.join(p, Role::EndDevice).is_ok() {}
            }
            let mut addrs: Vec<u16> = t.nodes().iter().map(|n| n.addr).collect();
            let n = addrs.len();
            addrs.sort_unstable();
            addrs.dedup();
            assert_eq!(addrs.len(), n, "{params:?}: duplicate address");
            for node in t.nodes().iter().skip(1) {
                // route down from the coordinator
                let mut cur = 0u16;
                let mut hops = Vec::new();
                while let Some(h) = t.next_hop(cur, node.addr) {
                    hops.push(h);
                    cur = h;
                    assert!(hops.len() <= params.lm as usize);
                }
                let mut want = t.path_to_root(node.addr);
                want.reverse();
                assert_eq!(hops, want[1..].to_vec(), "{params:?} → {:#x}", node.addr);
                // and back up
                assert_eq!(t.next_hop(node.addr, 0), node.parent);
            }
        }
    }

    #[test]
    fn address_spaces_beyond_16_bits_are_refused() {
        assert!(
            Tree::new(TreeParams {
                cm: 20,
                rm: 6,
                lm: 8
            })
            .is_err()
        );
        assert!(
            Tree::new(TreeParams {
                cm: 3,
                rm: 4,
                lm: 2
            })
            .is_err()
        );
        assert!(
            Tree::new(TreeParams {
                cm: 20,
                rm: 6,
                lm: 5
            })
            .is_ok()
        );
    }
}
