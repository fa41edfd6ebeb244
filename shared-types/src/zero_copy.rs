//! The `ZeroCopySend` marker on the messages, without a proc-macro.

/// Marks plain-data message types as safe to place in iceoryx2's shared memory, as
/// iceoryx2's `ZeroCopySend` derive would, without linking its proc-macro (and what that
/// brings) into every reader of the contract: `zero_copy_send!(Type { field, ... })`, with
/// `as "name"` for the type name a service is matched by. The field list is checked against
/// the type by an exhaustive pattern (a field left out does not compile) and each field must
/// itself be `ZeroCopySend`; the type must be `#[repr(C)]`, which its definition shows.
macro_rules! zero_copy_send {
    ($t:ident $(<const $n:ident: usize>)? { $($field:ident),* $(,)? } $(as $name:literal)?) => {
        // SAFETY: the type is `#[repr(C)]` and holds only the fields named here (the
        // exhaustive pattern below does not compile if one is missing), each of them
        // `ZeroCopySend` (checked below): numbers, arrays of numbers, and other types marked
        // with this macro; none is a pointer, a reference or a handle.
        unsafe impl$(<const $n: usize>)? iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend
            for $t$(<$n>)?
        {
            $(
                unsafe fn type_name() -> &'static str {
                    $name
                }
            )?
        }
        const _: () = {
            fn check<T: iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend>(_: &T) {}
            #[allow(dead_code)]
            fn every_field_is_zero_copy_send$(<const $n: usize>)?(v: &$t$(<$n>)?) {
                let $t { $($field),* } = v;
                $(check($field);)*
            }
        };
    };
}
pub(crate) use zero_copy_send;
