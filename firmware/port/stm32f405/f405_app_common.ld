/* Sections of an application image (included after MEMORY by slot_a.ld /
 * slot_b.ld). The vector table comes first (VTOR needs 512-byte alignment,
 * the slot start is 128K-aligned), then the image header the boot stub checks. */
ENTRY(Reset_Handler)

tgt_slot_origin = ORIGIN(SLOT);

TGT_STACK_SIZE = 4K;

SECTIONS
{
    .isr_vector : {
        KEEP(*(.isr_vector))
        . = 0x200;                 /* header at a fixed offset for the boot stub */
        KEEP(*(.image_header))
    } > SLOT

    .text : {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > SLOT

    .ARM.exidx : { *(.ARM.exidx*) } > SLOT

    _sidata = LOADADDR(.data);
    .data : {
        . = ALIGN(4);
        _sdata = .;
        *(.ramfunc .ramfunc.*)
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > SLOT

    .bss (NOLOAD) : {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    .stack (NOLOAD) : {
        . = ALIGN(8);
        _sstack = .;
        . = . + TGT_STACK_SIZE;
        _estack = .;
    } > RAM

    _image_end = LOADADDR(.data) + SIZEOF(.data);
    /DISCARD/ : { *(.ARM.attributes) }
}
