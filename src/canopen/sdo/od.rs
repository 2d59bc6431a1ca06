//! The object dictionary served by a simulated node's SDO server: (index, sub) →
//! value bytes (little-endian, CiA 301 §7.1.2), data type, access, PDO mappability.

use super::AbortCode;
use std::collections::HashMap;
use std::fmt;
use std::hash::{BuildHasherDefault, Hasher};

/// CiA 301 §7.1.2 data types the drives use. Fixed-size types have a byte size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DataType {
    Boolean,
    U8,
    U16,
    U32,
    U64,
    I8,
    I16,
    /// INTEGER24 (EPOS2 PVT velocity).
    I24,
    I32,
    I64,
    VisibleString,
    OctetString,
    Domain,
}

impl DataType {
    /// Size in bytes of a fixed-size type; `None` for strings and domains.
    pub fn size(self) -> Option<usize> {
        Some(match self {
            DataType::Boolean | DataType::U8 | DataType::I8 => 1,
            DataType::U16 | DataType::I16 => 2,
            DataType::I24 => 3,
            DataType::U32 | DataType::I32 => 4,
            DataType::U64 | DataType::I64 => 8,
            DataType::VisibleString | DataType::OctetString | DataType::Domain => return None,
        })
    }
}

impl fmt::Display for DataType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// SDO access of an entry (CiA 306 `AccessType`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Access {
    ReadOnly,
    WriteOnly,
    ReadWrite,
    /// Read-only and never changes.
    Const,
}

impl Access {
    pub fn readable(self) -> bool {
        !matches!(self, Access::WriteOnly)
    }
    pub fn writable(self) -> bool {
        matches!(self, Access::WriteOnly | Access::ReadWrite)
    }
}

/// One sub-object.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    pub value: Vec<u8>,
    pub data_type: DataType,
    pub access: Access,
    pub pdo_mappable: bool,
}

impl Entry {
    /// An entry of a fixed-size type, initialised to zero.
    pub fn zeroed(data_type: DataType, access: Access) -> Entry {
        Entry {
            value: vec![0; data_type.size().unwrap_or(0)],
            data_type,
            access,
            pdo_mappable: false,
        }
    }

    /// An entry holding `value` (LE bytes).
    pub fn new(data_type: DataType, access: Access, value: &[u8]) -> Entry {
        Entry {
            value: value.to_vec(),
            data_type,
            access,
            pdo_mappable: false,
        }
    }

    pub fn mappable(mut self) -> Entry {
        self.pdo_mappable = true;
        self
    }
}

/// Local (non-SDO) access errors.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OdError {
    #[error("object 0x{index:04X} does not exist")]
    NoObject { index: u16 },
    #[error("object 0x{index:04X} has no subindex {sub}")]
    NoSubindex { index: u16, sub: u8 },
    #[error("0x{index:04X}:{sub} is {actual}, accessed as {requested}")]
    TypeMismatch {
        index: u16,
        sub: u8,
        actual: DataType,
        requested: DataType,
    },
    #[error("0x{index:04X}:{sub} holds {got} bytes, {expected} expected")]
    Length {
        index: u16,
        sub: u8,
        expected: usize,
        got: usize,
    },
    #[error("value {value} does not fit in {data_type}")]
    OutOfRange { value: i64, data_type: DataType },
}

impl OdError {
    /// The SDO abort code for this error.
    pub fn abort_code(&self) -> AbortCode {
        match self {
            OdError::NoObject { .. } => AbortCode::NO_OBJECT,
            OdError::NoSubindex { .. } => AbortCode::NO_SUBINDEX,
            OdError::TypeMismatch { .. } | OdError::Length { .. } => AbortCode::LENGTH_MISMATCH,
            OdError::OutOfRange { .. } => AbortCode::INVALID_VALUE,
        }
    }
}

/// Called on every SDO write (after access and length checks, before the value is
/// stored) with (index, sub, new bytes). Returning an abort code rejects the write.
pub type WriteHook = Box<dyn FnMut(u16, u8, &[u8]) -> Result<(), AbortCode> + Send>;

/// The hash of an (index, sub) key: the 24 bits themselves, spread by one multiply. A
/// simulated drive reads and writes a dozen objects every millisecond; SipHash (or a
/// B-tree's search) would be most of the simulator's time.
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 << 8) | u64::from(b);
        }
    }
    fn write_u16(&mut self, v: u16) {
        self.0 = (self.0 << 16) | u64::from(v);
    }
    fn write_u8(&mut self, v: u8) {
        self.0 = (self.0 << 8) | u64::from(v);
    }
    fn finish(&self) -> u64 {
        self.0.wrapping_mul(0x9E37_79B9_7F4A_7C15)
    }
}

/// (index, sub) → [`Entry`].
#[derive(Default)]
pub struct ObjectDictionary {
    entries: HashMap<(u16, u8), Entry, BuildHasherDefault<KeyHasher>>,
    hook: Option<WriteHook>,
}

impl fmt::Debug for ObjectDictionary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ObjectDictionary")
            .field("entries", &self.iter().collect::<Vec<_>>())
            .field("hook", &self.hook.is_some())
            .finish()
    }
}

macro_rules! typed {
    ($get:ident, $set:ident, $t:ty, $dt:expr, $n:expr) => {
        #[doc = concat!("The value of a `", stringify!($dt), "` entry.")]
        pub fn $get(&self, index: u16, sub: u8) -> Result<$t, OdError> {
            let b = self.typed_bytes(index, sub, $dt)?;
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            Ok(<$t>::from_le_bytes(a))
        }
        #[doc = concat!("Stores into a `", stringify!($dt), "` entry (local access, no hook).")]
        pub fn $set(&mut self, index: u16, sub: u8, value: $t) -> Result<(), OdError> {
            self.set_typed(index, sub, $dt, &value.to_le_bytes())
        }
    };
}

impl ObjectDictionary {
    pub fn new() -> ObjectDictionary {
        ObjectDictionary::default()
    }

    /// Adds or replaces an entry.
    pub fn insert(&mut self, index: u16, sub: u8, entry: Entry) {
        self.entries.insert((index, sub), entry);
    }

    /// Installs the write hook (see [`WriteHook`]).
    pub fn set_write_hook(&mut self, hook: WriteHook) {
        self.hook = Some(hook);
    }

    pub fn entry(&self, index: u16, sub: u8) -> Option<&Entry> {
        self.entries.get(&(index, sub))
    }

    /// Every entry, in (index, sub) order.
    pub fn iter(&self) -> impl Iterator<Item = ((u16, u8), &Entry)> {
        let mut all: Vec<_> = self.entries.iter().map(|(&k, e)| (k, e)).collect();
        all.sort_unstable_by_key(|&(k, _)| k);
        all.into_iter()
    }

    pub fn has_object(&self, index: u16) -> bool {
        self.entries.keys().any(|&(i, _)| i == index)
    }

    /// Why (index, sub) is not there.
    fn missing(&self, index: u16, sub: u8) -> OdError {
        if self.has_object(index) {
            OdError::NoSubindex { index, sub }
        } else {
            OdError::NoObject { index }
        }
    }

    fn lookup(&self, index: u16, sub: u8) -> Result<&Entry, OdError> {
        self.entries
            .get(&(index, sub))
            .ok_or_else(|| self.missing(index, sub))
    }

    /// The raw value, local access (ignores the access type).
    pub fn get_raw(&self, index: u16, sub: u8) -> Result<&[u8], OdError> {
        Ok(&self.lookup(index, sub)?.value)
    }

    /// Replaces the raw value, local access (no access check, no hook); the length must
    /// match a fixed-size type.
    pub fn set_raw(&mut self, index: u16, sub: u8, value: &[u8]) -> Result<(), OdError> {
        self.set_checked(index, sub, None, value)
    }

    /// [`set_raw`](Self::set_raw), of an entry of type `dt` where one is given: one look-up.
    fn set_checked(
        &mut self,
        index: u16,
        sub: u8,
        dt: Option<DataType>,
        value: &[u8],
    ) -> Result<(), OdError> {
        let Some(e) = self.entries.get_mut(&(index, sub)) else {
            return Err(self.missing(index, sub));
        };
        if let Some(dt) = dt
            && e.data_type != dt
        {
            return Err(OdError::TypeMismatch {
                index,
                sub,
                actual: e.data_type,
                requested: dt,
            });
        }
        if let Some(n) = e.data_type.size()
            && n != value.len()
        {
            return Err(OdError::Length {
                index,
                sub,
                expected: n,
                got: value.len(),
            });
        }
        e.value.clear();
        e.value.extend_from_slice(value);
        Ok(())
    }

    fn typed_bytes(&self, index: u16, sub: u8, dt: DataType) -> Result<&[u8], OdError> {
        let e = self.lookup(index, sub)?;
        if e.data_type != dt {
            return Err(OdError::TypeMismatch {
                index,
                sub,
                actual: e.data_type,
                requested: dt,
            });
        }
        let n = dt.size().expect("typed access is fixed size");
        if e.value.len() != n {
            return Err(OdError::Length {
                index,
                sub,
                expected: n,
                got: e.value.len(),
            });
        }
        Ok(&e.value)
    }

    fn set_typed(&mut self, index: u16, sub: u8, dt: DataType, b: &[u8]) -> Result<(), OdError> {
        self.set_checked(index, sub, Some(dt), b)
    }

    typed!(get_u8, set_u8, u8, DataType::U8, 1);
    typed!(get_u16, set_u16, u16, DataType::U16, 2);
    typed!(get_u32, set_u32, u32, DataType::U32, 4);
    typed!(get_u64, set_u64, u64, DataType::U64, 8);
    typed!(get_i8, set_i8, i8, DataType::I8, 1);
    typed!(get_i16, set_i16, i16, DataType::I16, 2);
    typed!(get_i32, set_i32, i32, DataType::I32, 4);

    /// The value of an INTEGER24 entry, sign-extended.
    pub fn get_i24(&self, index: u16, sub: u8) -> Result<i32, OdError> {
        let b = self.typed_bytes(index, sub, DataType::I24)?;
        Ok(i24_from_le(&[b[0], b[1], b[2]]))
    }

    /// Stores into an INTEGER24 entry; fails outside -2^23..2^23.
    pub fn set_i24(&mut self, index: u16, sub: u8, value: i32) -> Result<(), OdError> {
        let b = i24_to_le(value).ok_or(OdError::OutOfRange {
            value: value.into(),
            data_type: DataType::I24,
        })?;
        self.set_typed(index, sub, DataType::I24, &b)
    }

    /// An SDO upload: the value, or the abort code (missing object/subindex, write-only).
    pub fn sdo_read(&self, index: u16, sub: u8) -> Result<&[u8], AbortCode> {
        let e = self.lookup(index, sub).map_err(|e| e.abort_code())?;
        if !e.access.readable() {
            return Err(AbortCode::WRITE_ONLY);
        }
        Ok(&e.value)
    }

    /// Checks an SDO download could go to (index, sub) before its data arrives.
    /// `size`: the indicated size, if any.
    pub fn sdo_check_write(
        &self,
        index: u16,
        sub: u8,
        size: Option<usize>,
    ) -> Result<(), AbortCode> {
        let e = self.lookup(index, sub).map_err(|e| e.abort_code())?;
        if !e.access.writable() {
            return Err(AbortCode::READ_ONLY);
        }
        if let (Some(n), Some(s)) = (e.data_type.size(), size)
            && n != s
        {
            return Err(AbortCode::LENGTH_MISMATCH);
        }
        Ok(())
    }

    /// An SDO download: access and length checks, then the write hook, then the store.
    pub fn sdo_write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        self.sdo_check_write(index, sub, Some(data.len()))?;
        if let Some(hook) = self.hook.as_mut() {
            hook(index, sub, data)?;
        }
        let e = self.entries.get_mut(&(index, sub)).expect("checked");
        e.value.clear();
        e.value.extend_from_slice(data);
        Ok(())
    }
}

/// INTEGER24 little-endian bytes, or `None` outside -2^23..2^23.
pub fn i24_to_le(value: i32) -> Option<[u8; 3]> {
    if !(-(1 << 23)..(1 << 23)).contains(&value) {
        return None;
    }
    let b = value.to_le_bytes();
    Some([b[0], b[1], b[2]])
}

/// Sign-extends INTEGER24 little-endian bytes.
pub fn i24_from_le(b: &[u8; 3]) -> i32 {
    i32::from_le_bytes([b[0], b[1], b[2], 0]) << 8 >> 8
}
